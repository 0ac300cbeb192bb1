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

import numba as nb
import numpy as np

from autopilot.control.registry import Param, control_law
from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import JIT, hat, rotvec_to_rot_nb, vee
from params import Airframe, BadInput


@nb.njit(**JIT)
def unit_derivatives(x, xd, xdd):
    """n = x/|x| and its first two derivatives, (A.3)/(A.6) (also (A.4)/(A.7))."""
    nx = np.sqrt(x @ x)
    xdx = x @ xd
    n = x / nx
    nd = xd / nx - xdx * x / nx ** 3
    ndd = (xdd / nx - 2.0 * xdx * xd / nx ** 3 - (xd @ xd + x @ xdd) * x / nx ** 3
           + 3.0 * xdx ** 2 * x / nx ** 5)
    return n, nd, ndd


@nb.njit(**JIT)
def projection(theta: np.ndarray, y: np.ndarray, delta: float, eps: float, gamma: np.ndarray) -> np.ndarray:
    """Projection operator (3.60) with f of (3.61): removes the outward part of y near the bound."""
    f = ((1.0 + eps) * (theta @ theta) - delta ** 2) / (eps * delta ** 2)
    grad = 2.0 * (1.0 + eps) * theta / (eps * delta ** 2)
    if f > 0.0 and y @ grad > 0.0:
        return y - f * (gamma @ np.outer(grad, grad) @ y) / (grad @ gamma @ grad)
    return y.copy()


@nb.njit(**JIT)
def _orthonormalize(r: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(r)
    return u @ vt


@nb.njit(**JIT)
def _clamp_cone(r_r: np.ndarray, delta: float, theta_m: float) -> np.ndarray:
    """Rotate R_r minimally so that its third axis is within theta_M of e3."""
    b = r_r[:, 2].copy()
    bp = np.sqrt(b[0] ** 2 + b[1] ** 2)
    if bp <= delta and b[2] > 0.0:
        return r_r
    if bp > 0.0:
        target = np.array([b[0] / bp * delta, b[1] / bp * delta, np.cos(theta_m)])
    else:
        target = np.array([0.0, 0.0, 1.0])
    axis = np.cross(b, target)
    s = np.sqrt(axis @ axis)
    if s <= 1e-12:
        return r_r
    ang = np.arctan2(s, b @ target)
    return rotvec_to_rot_nb(axis / s * ang) @ r_r


@nb.njit(**JIT)
def _reference(e_x, e_v, acc_d, jerk_d, snap_d, rd, wd, wdd, m, g, kx, kv):
    """f_c^d (3.41), R_c (3.39)-(3.43) and omega_c, omega_c' (3.49)-(3.50) via (A.3)-(A.14)."""
    e3 = np.array([0.0, 0.0, 1.0])
    f_d = -kx * e_x - kv * e_v + m * (acc_d - g * e3)
    a = -f_d                                                        # (A.9)
    ad = -((kx * kv / m) * e_x + (kv ** 2 / m - kx) * e_v + m * jerk_d)             # (A.10), Df = 0
    ev_dot = (-kx * e_x - kv * e_v) / m
    add = -((kx * kv / m) * e_v + (kv ** 2 / m - kx) * ev_dot + m * snap_d)         # (A.11), Df = 0
    b3, b3d, b3dd = unit_derivatives(a, ad, add)
    e1 = np.array([1.0, 0.0, 0.0])
    bd1 = rd @ e1
    bd1d = rd @ np.cross(wd, e1)
    bd1dd = rd @ (np.cross(wdd, e1) + np.cross(wd, np.cross(wd, e1)))
    c = np.cross(b3, bd1)                                           # (A.12)-(A.14)
    cd = np.cross(b3d, bd1) + np.cross(b3, bd1d)
    cdd = np.cross(b3dd, bd1) + 2.0 * np.cross(b3d, bd1d) + np.cross(b3, bd1dd)
    b2, b2d, b2dd = unit_derivatives(c, cd, cdd)
    b1 = np.cross(b2, b3)
    b1d = np.cross(b2d, b3) + np.cross(b2, b3d)                     # (A.5)
    b1dd = np.cross(b2dd, b3) + 2.0 * np.cross(b2d, b3d) + np.cross(b2, b3dd)   # (A.8)
    r_c = np.empty((3, 3))
    r_cd = np.empty((3, 3))
    r_cdd = np.empty((3, 3))
    for i in range(3):
        r_c[i, 0], r_c[i, 1], r_c[i, 2] = b1[i], b2[i], b3[i]
        r_cd[i, 0], r_cd[i, 1], r_cd[i, 2] = b1d[i], b2d[i], b3d[i]
        r_cdd[i, 0], r_cdd[i, 1], r_cdd[i, 2] = b1dd[i], b2dd[i], b3dd[i]
    w_c = vee(r_c.T @ r_cd)                                         # (3.49)
    hw = hat(w_c)
    w_cd = vee(r_c.T @ r_cdd - hw @ hw)                             # (3.50)
    return f_d, r_c, w_c, w_cd


@nb.njit(**JIT)
def _control_tick(r, e_x, e_v, w, acc_d, jerk_d, snap_d, rd, wd, wdd, r_dc_prev, w_rel_prev, dt, first,
                  m, g, kx, kv, kr, krdc, kw, inertia, psi_m, eps, theta_m, delta, gamma, out):
    """One control tick: writes f_c, tau_c (6), R_dc (9, row by row) and omega_dc (3) into ``out``
    (18 numbers: a returned array costs its boxing)."""
    f_d, r_c, w_c, w_cd = _reference(e_x, e_v, acc_d, jerk_d, snap_d, rd, wd, wdd, m, g, kx, kv)
    if first:
        r_r = _clamp_cone(_orthonormalize(r_c.T @ rd), delta, theta_m)
    else:
        # propagate R_dc with the previous tick's rate (3.46), re-expressed in the current R_c
        r_r = _clamp_cone(_orthonormalize(r_c.T @ (r_dc_prev @ rotvec_to_rot_nb(w_rel_prev * dt))), delta, theta_m)
    r_dc = r_c @ r_r
    # reference shaping error (3.33)-(3.35) and the desired relative rate (3.54)
    e_rdc = vee(krdc @ (r_dc @ rd.T))
    w_rd = r_r @ wd - w_c - r_r @ (rd.T @ e_rdc)
    b = r_r[:, 2].copy()
    bdot_d = np.cross(w_rd, b)                                      # (3.58)
    bp_dot = projection(b[:2].copy(), bdot_d[:2].copy(), delta, eps, gamma)   # (3.55), (3.60)
    b3_dot = -(b[0] * bp_dot[0] + b[1] * bp_dot[1]) / b[2]          # (3.56), sign derived
    bdot = np.array([bp_dot[0], bp_dot[1], b3_dot])
    w_r = np.cross(b, bdot) + (b @ w_rd) * b                         # (3.53)
    w_dc = r_r.T @ (w_c + w_r)                                       # (3.47)
    if bp_dot[0] == bdot_d[0] and bp_dot[1] == bdot_d[1]:
        # projection inactive: w_r = w_r^d and w_dc = w_d - R_d^T e_R^dc (3.47), whose
        # derivative is w_d' up to the (neglected) derivative of the shaping error
        w_dcd = wdd.copy()
    else:
        w_dcd = -r_r.T @ (hat(w_r) @ (w_c + w_r)) + r_r.T @ w_cd     # (3.48) with w_r' = 0
    # control law (3.67)-(3.70) on the modified reference
    r_e = r @ r_dc.T
    e_r = vee(kr @ r_e)
    psi = 0.5 * np.trace(kr @ (np.eye(3) - r_e))
    c = (psi_m - psi) / psi_m
    f_c = c * (r_dc.T @ f_d)
    e_w = w - w_dc
    tau = -r_dc.T @ e_r - kw @ e_w + inertia @ w_dcd + np.cross(w_dc, inertia @ w)
    for i in range(3):
        out[i] = f_c[i]
        out[3 + i] = tau[i]
        out[15 + i] = w_dc[i]
        for j in range(3):
            out[6 + 3 * i + j] = r_dc[i, j]


@control_law("geometric-cone", "geometric control with dynamic reference attitude and thrust cone, thesis §3.2",
             parameters=(
                 Param("GC_KX", 16.0, 0.0, 500.0, "1/s^2", "position gain (thesis Table 3.2)", option="kx"),
                 Param("GC_KV", 4.0, 0.0, 500.0, "1/s", "velocity gain", option="kv"),
                 Param("GC_KR", 0.75, 0.0, 50.0, "N m/rad", "attitude gain", option="kr"),
                 Param("GC_KW", 0.1875, 0.0, 50.0, "N m s/rad", "rate gain", option="kw"),
                 Param("GC_THETA_M", 0.5235987755982988, 0.01, 1.5, "rad", "thrust-cone half-angle (30 deg)",
                       option="theta_m")),
             full_actuation=True)
class GeometricCone:
    """Thesis §3.2 with Table 3.2 gains; ``theta_m`` is the cone half-angle (30 deg default)."""

    name = "geometric-cone"

    def __init__(self, airframe: Airframe, kx: float = 16.0, kv: float = 4.0, kr: float = 0.75,
                 kw: float = 0.1875, psi_m: float = 40.0, krdc_factor: float = 2.0, eps: float = 0.1,
                 theta_m: float = math.radians(30.0), gamma: float = 10.0):
        if not 0.0 < theta_m < math.pi / 2:
            raise BadInput(f"cone half-angle must be in (0, 90) deg, got {math.degrees(theta_m):g}")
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
        self._r_dc: np.ndarray | None = None
        self._w_rel = np.zeros(3)
        self._t_last: float | None = None
        self.last_rdc: np.ndarray | None = None

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        first = self._r_dc is None or self._t_last is None or state.t <= self._t_last
        dt = 0.0 if first else state.t - self._t_last
        self._t_last = state.t
        out = np.empty(18)
        _control_tick(
            state.rotation, state.position - sp.position, state.velocity - sp.velocity,
            np.ascontiguousarray(state.angular_velocity, dtype=float), sp.acceleration, sp.jerk, sp.snap,
            np.ascontiguousarray(sp.rotation, dtype=float), sp.angular_velocity, sp.angular_acceleration,
            self._r_dc if self._r_dc is not None else np.eye(3), self._w_rel, dt, first,
            self.mass, self.g, self.kx, self.kv, self.kr, self.krdc, self.kw, self.inertia,
            self.psi_m, self.eps, self.theta_m, self.delta, self.gamma, out)
        r_dc = out[6:15].reshape(3, 3)
        self._r_dc = r_dc
        self._w_rel = out[15:18]
        self.last_rdc = r_dc
        return WrenchSetpoint.of_vector(state.t, out[0:6])
