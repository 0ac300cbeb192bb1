"""Feedback linearization with dynamic extension (thesis §2.1, Ryll et al. 2015):
(2.11)-(2.22), the null-space energy optimisation (2.24)-(2.29) with Table 2.1, closed-loop
roots (2.38)/(2.39), integration (2.19)-(2.20).

The law works at actuator level. Its inputs u = (Omega_1^2..Omega_R^2, alpha_1..alpha_T) are
controller states; it commands their rates and integrates them (2.19)-(2.20). With the reduced
model (2.6) (no actuator dynamics, no gyroscopic or inertial coupling),

    [pddot; wdot] = f + J_R Jbar(u),  J_R = blkdiag(R / m, J^-1),  Jbar = the body wrench of u

and one more derivative (2.16) makes the rates of u appear:

    [pdddot; wddot] = A(u) udot + d,   A = J_R dWrench/du,   d = [(1/m) R hat(w) F_b; 0]

so ``udot = A^+ ([pdddot_r; wddot_r] - d) + (I - A^+ A) z`` (2.17) with

    pdddot_r = pdddot_d + K_p1 (pddot_d - pddot) + K_p2 (v_d - v) + K_p3 (p_d - p)     (2.21)
    wddot_r  = wddot_d + K_w1 (wdot_d - wdot) + K_w2 (w_d - w) + K_w3 e_R               (2.22)

(errors desired - actual, e_R of (2.23)). pddot and wdot are needed as feedback (the thesis
notes this, §2.1.7): they are taken from the state message when it carries them (the in-process
harness passes the true accelerations, as an accelerometer and a differentiated gyro would),
else from the model (2.6) evaluated at the controller's own u, which ignores actuator lag.
dWrench/du is the allocation's input Jacobian, so for the tilt-arm it is
exactly the thesis' [F(alpha); tau(alpha)] of (2.7)-(2.8) and the sum of (2.16) (with the signed
squared speeds the thesis needs, docs/architecture.md §6, folded into the spin signs of the geometry).

The null-space term z = -k_H [grad_w H; 0] (2.29) descends H = sum h(Omega_i^2) of
(2.24)-(2.27): a tan^2 barrier between Omega_min^2 and the hover speed squared (2.28), a
quadratic above it; Table 2.1: Omega_min = 120 rad/s, k_h1 = 1e10, k_h2 = 4.5, k_H = 1e-4.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from autopilot.allocation import Allocator, wrench_and_jacobian
from autopilot.control.base import gains_from_roots
from autopilot.control.registry import Param, control_law
from autopilot.messages import ActuatorSetpoint, Setpoint, VehicleState
from autopilot.rotation import JIT, vee
from params import Airframe, BadInput


__all__ = ["ActuatorSetpoint", "FeedbackLinearizationDynExt", "energy_gradient"]


@nb.njit(**JIT)
def energy_gradient(w: np.ndarray, om_min2: float, om_hover2: float, kh1: float, kh2: float) -> np.ndarray:
    """d/dw of H(w) = sum h(|w_i|), (2.24)-(2.27); below Omega_min^2 the barrier is capped."""
    g1 = math.pi / (2.0 * (om_hover2 - om_min2))          # (2.26)
    g2 = -g1 * om_hover2                                   # (2.27)
    out = np.zeros_like(w)
    for i in range(w.shape[0]):
        a = abs(w[i])
        if a > om_hover2:
            d = 2.0 * kh2 * (a - om_hover2)
        else:
            x = max(g1 * a + g2, -0.49 * math.pi)          # tan^2 barrier, finite at the floor
            d = kh1 * 2.0 * math.tan(x) / math.cos(x) ** 2 * g1
        out[i] = d if w[i] >= 0.0 else -d
    return out


@nb.njit(**JIT)
def _rates(u, r, w, acc, wdot, have_acc, p_err, v_err, acc_d, jerk_d, e_r, w_err, wd_d, wdd_d,
           e, vi, tilt_rotor, li, kt, mass, g, inertia_inv, kp, kw, kh, om_min2, om_hover2, kh1, kh2):
    """udot of (2.17) with (2.21)-(2.22) and the null-space term (2.29)."""
    n_r = vi.shape[0]
    wrench, jac = wrench_and_jacobian(u, e, vi, tilt_rotor, li, kt)
    f_b = wrench[:3].copy()
    m_b = wrench[3:].copy()
    if not have_acc:
        acc = np.array([0.0, 0.0, g]) + r @ f_b / mass           # pddot from the model (2.6)
        wdot = inertia_inv @ m_b                                  # wdot from the model (2.6)
    jerk_r = jerk_d + kp[0] * (acc_d - acc) + kp[1] * v_err + kp[2] * p_err             # (2.21)
    wddot_r = wdd_d + kw[0] * (wd_d - wdot) + kw[1] * w_err + kw[2] * e_r              # (2.22)
    n = u.shape[0]
    a = np.empty((6, n))
    a[:3] = r @ jac[:3] / mass                                    # A of (2.16)
    a[3:] = inertia_inv @ jac[3:]
    d = np.zeros(6)
    d[:3] = r @ np.cross(w, f_b) / mass
    rhs = np.concatenate((jerk_r, wddot_r)) - d
    a_pinv = np.linalg.pinv(a)       # rank 6 in (2.16); the SVD form cannot blow up if A loses rank
    z = np.zeros(n)
    if kh > 0.0:
        z[:n_r] = -kh * energy_gradient(u[:n_r], om_min2, om_hover2, kh1, kh2)      # (2.29)
    return a_pinv @ rhs + z - a_pinv @ (a @ z)                    # (2.17)


@control_law("fl-dynext", "feedback linearization with dynamic extension and energy optimisation, thesis §2.1",
             parameters=(
                 Param("FLD_P_ROOT1", -0.5, -50.0, -0.01, "1/s", "position loop closed-loop root 1 (thesis "
                       "(2.35)-(2.39))", "position_roots", 0),
                 Param("FLD_P_ROOT2", -1.0, -50.0, -0.01, "1/s", "position loop closed-loop root 2",
                       "position_roots", 1),
                 Param("FLD_P_ROOT3", -1.2, -50.0, -0.01, "1/s", "position loop closed-loop root 3",
                       "position_roots", 2),
                 Param("FLD_A_ROOT1", -0.5, -100.0, -0.01, "1/s", "attitude loop closed-loop root 1",
                       "attitude_roots", 0),
                 Param("FLD_A_ROOT2", -3.0, -100.0, -0.01, "1/s", "attitude loop closed-loop root 2",
                       "attitude_roots", 1),
                 Param("FLD_A_ROOT3", -5.0, -100.0, -0.01, "1/s", "attitude loop closed-loop root 3",
                       "attitude_roots", 2),
                 Param("FLD_OMEGA_MIN", 120.0, 0.0, 600.0, "rad/s", "rotor speed floor of the energy optimisation",
                       "omega_min"),
                 Param("FLD_KH", 1e-4, 0.0, 1.0, "", "energy optimisation gain k_H (0 = off)", "kh")),
             full_actuation=True, airborne_start=True, reads_accelerations=True,
             build=lambda cls, ctx, **o: cls(ctx.airframe, ctx.allocator, **o))
class FeedbackLinearizationDynExt:
    """Thesis §2.1. Declared ``airborne_start``: from the ground its integrated actuator states
    wind up while the ground holds the vehicle (the measured accelerations stay zero), so every
    runner refuses that pairing. It reads the measured linear and angular accelerations
    (``reads_accelerations``)."""

    name = "fl-dynext"

    def __init__(self, airframe: Airframe, allocator: Allocator,
                 position_roots=(-0.5, -1.0, -1.2), attitude_roots=(-0.5, -3.0, -5.0),
                 omega_min: float = 120.0, kh1: float = 1e10, kh2: float = 4.5, kh: float = 1e-4):
        if allocator.rank < 6:
            raise BadInput(f"fl-dynext needs a fully actuated airframe; {airframe.name!r} has rank {allocator.rank}")
        self.alloc = allocator
        self.mass = airframe.mass_kg
        self.g = airframe.gravity_m_s2
        self.inertia = np.array(airframe.inertia_kg_m2)
        self.inertia_inv = np.linalg.inv(self.inertia)
        self.kp = gains_from_roots(position_roots)
        self.kw = gains_from_roots(attitude_roots)
        self.n_r = airframe.n_rotors
        self.n_t = airframe.n_tilts
        self.om_min2 = omega_min ** 2
        self.om_hover2 = float(np.mean(allocator.trim.rotor_speed_rad_s ** 2))    # (2.28)
        self.kh1, self.kh2, self.kh = kh1, kh2, kh
        self._e = np.ascontiguousarray(allocator.matrix)
        self._vi = np.ascontiguousarray(allocator.eff.vertical_index, dtype=np.int64)
        self._tr = np.array(airframe.tilting_rotors, dtype=np.int64)
        self._li = np.ascontiguousarray(allocator.eff.lateral_index[self._tr], dtype=np.int64)
        self._kt = np.array([r.thrust_coef_n_s2 for r in airframe.rotors])
        self._kp = np.array(self.kp)
        self._kw = np.array(self.kw)
        self._zero3 = np.zeros(3)
        self._lo = np.concatenate([[r.motor.speed_min_rad_s ** 2 for r in airframe.rotors],
                                   [airframe.rotors[i].tilt.min_rad for i in airframe.tilting_rotors]])
        self._hi = np.concatenate([[r.motor.speed_max_rad_s ** 2 for r in airframe.rotors],
                                   [airframe.rotors[i].tilt.max_rad for i in airframe.tilting_rotors]])
        self.reset()

    def reset(self) -> None:
        self.u = np.concatenate([self.alloc.trim.rotor_speed_rad_s ** 2, self.alloc.trim.tilt_rad])
        self._udot = np.zeros_like(self.u)
        self._t_last: float | None = None

    def _speeds_tilts(self):
        return np.sqrt(self.u[:self.n_r]), self.u[self.n_r:]

    def update(self, state: VehicleState, sp: Setpoint) -> ActuatorSetpoint:
        if not sp.armed:
            self.reset()
        # (2.19)-(2.20): forward Euler over the elapsed simulation time, with the actuators' limits
        if self._t_last is not None and state.t > self._t_last:
            self.u = np.clip(self.u + self._udot * (state.t - self._t_last), self._lo, self._hi)
        self._t_last = state.t
        r = state.rotation
        w = np.ascontiguousarray(state.angular_velocity, dtype=float)
        # pddot and wdot: measured when the state carries them, else from the model (2.6) at u
        have = state.acceleration is not None and state.angular_acceleration is not None
        acc = state.acceleration if have else self._zero3
        wdot = state.angular_acceleration if have else self._zero3
        rd = np.ascontiguousarray(sp.rotation, dtype=float)
        e_r = 0.5 * vee(r.T @ rd - rd.T @ r)                                           # (2.23)
        self._udot = _rates(self.u, r, w, acc, wdot, have, sp.position - state.position,
                            sp.velocity - state.velocity, sp.acceleration, sp.jerk, e_r,
                            sp.angular_velocity - w, sp.angular_acceleration, sp.angular_jerk,
                            self._e, self._vi, self._tr, self._li, self._kt, self.mass, self.g,
                            self.inertia_inv, self._kp, self._kw, self.kh, self.om_min2,
                            self.om_hover2, self.kh1, self.kh2)
        om, al = self._speeds_tilts()
        return ActuatorSetpoint(t=state.t, rotor_speed_rad_s=om, tilt_rad=al.copy())
