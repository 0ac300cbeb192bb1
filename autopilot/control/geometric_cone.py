"""Geometric tracking control with a dynamic reference attitude and the cone constraint
(thesis §3.2, Invernizzi & Lovera 2017b): (3.26)-(3.70), Appendix A, Table 3.2.

Per control tick:

1. the desired force f_c^d = -K_x e_x - K_v e_v + m (pddot_d - g e3) (3.41)/(3.69) and
   a = -f_c^d with its derivatives (A.9)-(A.11);
2. R_c = [b_c1 b_c2 b_c3] with b_c3 = a / |a| (3.40), b_c2 = b_c3 x b_d1 / |.| (3.42),
   b_c1 = b_c2 x b_c3 (3.43), and R_c', R_c'' from (A.3)-(A.8); omega_c, omega_c' (3.49)-(3.50);
3. the relative rotation R_r (R_dc = R_c R_r, (3.38)) integrated from (3.52)-(3.54), its third
   axis b_r3 kept inside the cone of half-angle theta_M about b_c3 by the projection operator
   (3.55)-(3.61); omega_dc, omega_dc' (3.47)-(3.48) with omega_r' = 0 while the projection acts
   (it is not differentiable, as the thesis notes) and omega_dc' = omega_d' while it does not;
4. f_c = c(Psi) R_dc^T f_c^d (3.67) and tau_c = -R_dc^T e_R - K_w e_w^dc + J omega_dc' +
   omega_dc x J w (3.68), c from (3.70).

Choices where the extracted text is ambiguous or garbled (derived from first principles):

- (A.10)-(A.11) are used with the force-delivery error Df = 0 (the delivered force taken as
  commanded): with Df = R f_c - f_c^d the closed loop is m e_v' = -K_x e_x - K_v e_v + Df, which
  reproduces (A.10); (A.15)-(A.16) are garbled in the source, and Df only enters feed-forward.
- (3.56) is written without its minus sign: for a unit b_r3, b3' = -(b1 b1' + b2 b2') / b3.
- The force scaling c(Psi) uses the tracking error of the *modified* reference, R R_dc^T with
  K_R (what the scaling is for: keeping R f_c close to f_c^d); the reference-shaping error
  e_R^dc of (3.54) uses R_dc R_d^T with K_R^dc (3.33)-(3.35).
- Discrete time: R_dc is propagated with the previous tick's rate omega_dc (3.46) and then
  re-expressed in the current R_c frame, so the motion of R_c between ticks is compensated
  exactly. Integrating R_r' = hat(omega_r) R_r (3.52) instead relies on the model-based omega_c of
  Appendix A to cancel R_c's motion; with the real (lagging) force delivery that cancellation is
  imperfect and the reference drifts: with Table 3.1's gains (K_v = 8) that version diverged
  even with ideal actuators. Appendix A still gives omega_c, omega_c' for (3.47)-(3.48) and
  (3.54). b_r3's in-plane part is clamped to delta = sin(theta_M) after each step (the discrete
  step can overshoot the bound by O(dt^2)).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import hat, vee
from params import Airframe


def _unit_derivs(x, xd, xdd):
    """n = x/|x| and its first two derivatives, (A.3)/(A.6) (also (A.4)/(A.7))."""
    nx = np.linalg.norm(x)
    xdx = x @ xd
    n = x / nx
    nd = xd / nx - xdx * x / nx ** 3
    ndd = (xdd / nx - 2.0 * xdx * xd / nx ** 3 - (xd @ xd + x @ xdd) * x / nx ** 3
           + 3.0 * xdx ** 2 * x / nx ** 5)
    return n, nd, ndd


def projection(theta: np.ndarray, y: np.ndarray, delta: float, eps: float, gamma: np.ndarray) -> np.ndarray:
    """Projection operator (3.60) with f of (3.61): removes the outward part of y near the bound."""
    f = ((1.0 + eps) * (theta @ theta) - delta ** 2) / (eps * delta ** 2)
    grad = 2.0 * (1.0 + eps) * theta / (eps * delta ** 2)
    if f > 0.0 and y @ grad > 0.0:
        return y - f * (gamma @ np.outer(grad, grad) @ y) / (grad @ gamma @ grad)
    return y


def _exp(w: np.ndarray) -> np.ndarray:
    th = np.linalg.norm(w)
    k = hat(w)
    if th < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + math.sin(th) / th * k + (1.0 - math.cos(th)) / th ** 2 * (k @ k)


def _orthonormalize(r: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(r)
    return u @ vt


class GeometricCone:
    """Thesis §3.2 with Table 3.2 gains; ``theta_m`` is the cone half-angle (30 deg default)."""

    name = "geometric-cone"

    def __init__(self, airframe: Airframe, kx: float = 16.0, kv: float = 4.0, kr: float = 0.75,
                 kw: float = 0.1875, psi_m: float = 40.0, krdc_factor: float = 2.0, eps: float = 0.1,
                 theta_m: float = math.radians(30.0), gamma: float = 10.0):
        if not 0.0 < theta_m < math.pi / 2:
            raise ValueError(f"cone half-angle must be in (0, 90) deg, got {math.degrees(theta_m):g}")
        self.mass = airframe.mass_kg
        self.g = airframe.gravity_m_s2
        self.inertia = np.array(airframe.inertia_kg_m2)
        self.kx, self.kv = kx, kv
        self.kr = np.eye(3) * kr
        self.krdc = self.kr * krdc_factor
        self.kw = np.eye(3) * kw
        self.psi_m = psi_m
        self.eps = eps
        self.theta_m = theta_m
        self.delta = math.sin(theta_m)
        self.gamma = np.eye(2) * gamma
        self.reset()

    def reset(self) -> None:
        self._r_r: np.ndarray | None = None
        self._r_dc: np.ndarray | None = None
        self._w_rel = np.zeros(3)
        self._t_last: float | None = None
        self.last_rdc: np.ndarray | None = None

    def _reference(self, state: VehicleState, sp: Setpoint):
        m, kx, kv = self.mass, self.kx, self.kv
        e3 = np.array([0.0, 0.0, 1.0])
        e_x = state.position - sp.position
        e_v = state.velocity - sp.velocity
        f_d = -kx * e_x - kv * e_v + m * (sp.acceleration - self.g * e3)
        a = -f_d                                                        # (A.9)
        ad = -((kx * kv / m) * e_x + (kv ** 2 / m - kx) * e_v + m * sp.jerk)            # (A.10), Df = 0
        ev_dot = (-kx * e_x - kv * e_v) / m
        add = -((kx * kv / m) * e_v + (kv ** 2 / m - kx) * ev_dot + m * sp.snap)        # (A.11), Df = 0
        b3, b3d, b3dd = _unit_derivs(a, ad, add)
        rd, wd, wdd = sp.rotation, sp.angular_velocity, sp.angular_acceleration
        e1 = np.array([1.0, 0.0, 0.0])
        bd1 = rd @ e1
        bd1d = rd @ np.cross(wd, e1)
        bd1dd = rd @ (np.cross(wdd, e1) + np.cross(wd, np.cross(wd, e1)))
        c = np.cross(b3, bd1)                                           # (A.12)-(A.14)
        cd = np.cross(b3d, bd1) + np.cross(b3, bd1d)
        cdd = np.cross(b3dd, bd1) + 2.0 * np.cross(b3d, bd1d) + np.cross(b3, bd1dd)
        b2, b2d, b2dd = _unit_derivs(c, cd, cdd)
        b1 = np.cross(b2, b3)
        b1d = np.cross(b2d, b3) + np.cross(b2, b3d)                     # (A.5)
        b1dd = np.cross(b2dd, b3) + 2.0 * np.cross(b2d, b3d) + np.cross(b2, b3dd)   # (A.8)
        r_c = np.column_stack([b1, b2, b3])
        r_cd = np.column_stack([b1d, b2d, b3d])
        r_cdd = np.column_stack([b1dd, b2dd, b3dd])
        w_c = vee(r_c.T @ r_cd)                                         # (3.49)
        w_cd = vee(r_c.T @ r_cdd - hat(w_c) @ hat(w_c))                 # (3.50)
        return f_d, r_c, w_c, w_cd

    def _clamp_cone(self, r_r: np.ndarray) -> np.ndarray:
        """Rotate R_r minimally so that its third axis is within theta_M of e3."""
        b = r_r[:, 2]
        bp = np.linalg.norm(b[:2])
        if bp <= self.delta and b[2] > 0.0:
            return r_r
        target = np.array([b[0] / bp * self.delta, b[1] / bp * self.delta, math.cos(self.theta_m)]) if bp > 0 \
            else np.array([0.0, 0.0, 1.0])
        axis = np.cross(b, target)
        s = np.linalg.norm(axis)
        ang = math.atan2(s, b @ target)
        return _exp(axis / s * ang) @ r_r if s > 1e-12 else r_r

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        f_d, r_c, w_c, w_cd = self._reference(state, sp)
        first = self._r_dc is None or self._t_last is None or state.t <= self._t_last
        if first:
            self._r_r = self._clamp_cone(_orthonormalize(r_c.T @ sp.rotation))
        else:
            # propagate the modified reference R_dc with the previous tick's relative rate,
            # (3.46): R_dc+ = R_dc exp(hat(w_dc) dt), and re-express it in the current R_c frame.
            # The motion of R_c between ticks is thereby compensated exactly (the -w_c term of
            # (3.54) does that in continuous time, from the model-based derivatives of App. A).
            dt = state.t - self._t_last
            r_dc_prop = self._r_dc @ _exp(self._w_rel * dt)
            self._r_r = self._clamp_cone(_orthonormalize(r_c.T @ r_dc_prop))
        self._t_last = state.t
        r_r = self._r_r
        r_dc = r_c @ r_r
        # reference shaping error (3.33)-(3.35) and the desired relative rate (3.54)
        e_rdc = vee(self.krdc @ (r_dc @ sp.rotation.T))
        w_rd = r_r @ sp.angular_velocity - w_c - r_r @ sp.rotation.T @ e_rdc
        b = r_r[:, 2]
        bdot_d = np.cross(w_rd, b)                                      # (3.58)
        bp_dot = projection(b[:2], bdot_d[:2], self.delta, self.eps, self.gamma)   # (3.55), (3.60)
        b3_dot = -(b[0] * bp_dot[0] + b[1] * bp_dot[1]) / b[2]          # (3.56), sign derived
        bdot = np.array([bp_dot[0], bp_dot[1], b3_dot])
        w_r = np.cross(b, bdot) + (b @ w_rd) * b                         # (3.53)
        w_dc = r_r.T @ (w_c + w_r)                                       # (3.47)
        if np.array_equal(bp_dot, bdot_d[:2]):
            # projection inactive: w_r = w_r^d and w_dc = w_d - R_d^T e_R^dc (3.47), whose
            # derivative is w_d' up to the (neglected) derivative of the shaping error
            w_dcd = sp.angular_acceleration
        else:
            w_dcd = -r_r.T @ hat(w_r) @ (w_c + w_r) + r_r.T @ w_cd       # (3.48) with w_r' = 0
        self.last_rdc = r_dc
        self._r_dc = r_dc
        self._w_rel = w_dc
        # control law (3.67)-(3.70) on the modified reference
        r = state.rotation
        r_e = r @ r_dc.T
        e_r = vee(self.kr @ r_e)
        psi = 0.5 * np.trace(self.kr @ (np.eye(3) - r_e))
        c = (self.psi_m - psi) / self.psi_m
        f_c = c * (r_dc.T @ f_d)
        w = state.angular_velocity
        e_w = w - w_dc
        tau = -r_dc.T @ e_r - self.kw @ e_w + self.inertia @ w_dcd + np.cross(w_dc, self.inertia @ w)
        return WrenchSetpoint(t=state.t, force=f_c, torque=tau)
