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
else from the model (2.6) evaluated at the controller's own u, which ignores actuator lag. dWrench/du is the allocation's input Jacobian, so for the tilt-arm it is
exactly the thesis' [F(alpha); tau(alpha)] of (2.7)-(2.8) and the sum of (2.16) (with the signed
squared speeds the thesis needs, design.md §3, folded into the spin signs of the geometry).

The null-space term z = -k_H [grad_w H; 0] (2.29) descends H = sum h(Omega_i^2) of
(2.24)-(2.27): a tan^2 barrier between Omega_min^2 and the hover speed squared (2.28), a
quadratic above it; Table 2.1: Omega_min = 120 rad/s, k_h1 = 1e10, k_h2 = 4.5, k_H = 1e-4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.allocation import Allocator
from autopilot.control.base import gains_from_roots
from autopilot.messages import Setpoint, VehicleState
from autopilot.rotation import hat, vee
from params import Airframe


@dataclass(frozen=True, eq=False)
class ActuatorSetpoint:
    """Actuator-level command: rotor speeds (rad/s) and tilt angles (rad), for the allocation."""

    t: float
    rotor_speed_rad_s: np.ndarray
    tilt_rad: np.ndarray


def energy_gradient(w: np.ndarray, om_min2: float, om_hover2: float, kh1: float, kh2: float) -> np.ndarray:
    """d/dw of H(w) = sum h(|w_i|), (2.24)-(2.27); below Omega_min^2 the barrier is capped."""
    g1 = math.pi / (2.0 * (om_hover2 - om_min2))          # (2.26)
    g2 = -g1 * om_hover2                                   # (2.27)
    out = np.zeros_like(w)
    for i, wi in enumerate(w):
        a = abs(wi)
        if a > om_hover2:
            d = 2.0 * kh2 * (a - om_hover2)
        else:
            x = max(g1 * a + g2, -0.49 * math.pi)          # tan^2 barrier, finite at the floor
            d = kh1 * 2.0 * math.tan(x) / math.cos(x) ** 2 * g1
        out[i] = d * math.copysign(1.0, wi)
    return out


class FeedbackLinearizationDynExt:
    name = "fl-dynext"

    def __init__(self, airframe: Airframe, allocator: Allocator,
                 position_roots=(-0.5, -1.0, -1.2), attitude_roots=(-0.5, -3.0, -5.0),
                 omega_min: float = 120.0, kh1: float = 1e10, kh2: float = 4.5, kh: float = 1e-4):
        if allocator.rank < 6:
            raise ValueError(f"fl-dynext needs a fully actuated airframe; {airframe.name!r} has rank {allocator.rank}")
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
        # (2.19)-(2.20): forward Euler over the elapsed simulation time, with the actuators' limits
        if self._t_last is not None and state.t > self._t_last:
            self.u = np.clip(self.u + self._udot * (state.t - self._t_last), self._lo, self._hi)
        self._t_last = state.t
        om, al = self._speeds_tilts()
        r = state.rotation
        w = state.angular_velocity
        wrench = self.alloc.wrench_from_actuators(om, al)
        f_b, m_b = wrench[:3], wrench[3:]
        e3 = np.array([0.0, 0.0, self.g])
        # pddot and wdot: measured when the state carries them, else from the model (2.6) at u
        acc = state.acceleration if state.acceleration is not None else e3 + r @ f_b / self.mass
        wdot = (state.angular_acceleration if state.angular_acceleration is not None
                else self.inertia_inv @ m_b)
        k1, k2, k3 = self.kp
        jerk_r = (sp.jerk + k1 * (sp.acceleration - acc) + k2 * (sp.velocity - state.velocity)
                  + k3 * (sp.position - state.position))                              # (2.21)
        e_r = 0.5 * vee(r.T @ sp.rotation - sp.rotation.T @ r)                        # (2.23)
        c1, c2, c3 = self.kw
        wddot_r = (sp.angular_jerk + c1 * (sp.angular_acceleration - wdot)
                   + c2 * (sp.angular_velocity - w) + c3 * e_r)                        # (2.22)
        jac = self.alloc.input_jacobian(om, al)                                        # d wrench / d u
        a = np.vstack([r @ jac[:3] / self.mass, self.inertia_inv @ jac[3:]])           # A of (2.16)
        d = np.concatenate([r @ (hat(w) @ f_b) / self.mass, np.zeros(3)])
        a_pinv = a.T @ np.linalg.solve(a @ a.T, np.eye(6))                            # rank 6 (2.16)
        z = np.zeros_like(self.u)
        if self.kh > 0.0:
            z[:self.n_r] = -self.kh * energy_gradient(self.u[:self.n_r], self.om_min2, self.om_hover2,
                                                      self.kh1, self.kh2)              # (2.29)
        self._udot = a_pinv @ (np.concatenate([jerk_r, wddot_r]) - d) + z - a_pinv @ (a @ z)   # (2.17)
        return ActuatorSetpoint(t=state.t, rotor_speed_rad_s=om, tilt_rad=al.copy())
