"""Geometric control on SE(3), fully actuated case (thesis §3.1, Invernizzi & Lovera 2017a),
and the same law with integral action (``geometric-int``, the thesis' first future-work item).

Errors are actual - desired with the left attitude error (design.md §3):
``e_p = p - p_d`` (3.1), ``e_v = v - v_d`` (3.2), ``R_e = R R_d^T`` (3.3),
``e_R = skew(K_R R_e)^v`` (3.9), ``e_w = w - w_d`` (3.6). The law (3.16)-(3.18):

    f_c^d = -K_p e_p - K_v e_v + m (vdot_d - g e3)          (3.18)
    f_c   = R^T f_c^d                                       (3.16)
    tau_c = -R_d^T e_R - K_w e_w + J wdot_d + w_d x J w     (3.17)

Gains of Table 3.1: K_p = 12, K_v = 8, K_R = 0.4, K_w = 0.15 (times I_3). Without integral
action a constant force F settles at e_p = F / K_p and a constant torque at
sin(theta) = tau / K_R (thesis §4.3).

``GeometricIntegral`` adds ``-K_ip int(e_p)`` to f_c^d and ``-K_iR int(R_d^T e_R)`` to tau_c
(clamped integrators, anti-windup), which removes those steady errors while leaving the
proportional-derivative structure, hence the law's robustness margins near the design point,
as they are.
"""

from __future__ import annotations

import numpy as np

from autopilot.control.base import Integrator
from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import vee
from params import Airframe


class Geometric:
    """Thesis (3.16)-(3.18) with Table 3.1 gains by default."""

    name = "geometric"

    def __init__(self, airframe: Airframe, kp: float = 12.0, kv: float = 8.0, kr: float = 0.4,
                 kw: float = 0.15):
        self.mass = airframe.mass_kg
        self.g = airframe.gravity_m_s2
        self.inertia = np.array(airframe.inertia_kg_m2)
        self.kp, self.kv = kp, kv
        self.kr = np.eye(3) * kr
        self.kw = np.eye(3) * kw

    def reset(self) -> None:
        pass

    def errors(self, state: VehicleState, sp: Setpoint):
        r = state.rotation
        e_p = state.position - sp.position
        e_v = state.velocity - sp.velocity
        e_r = vee(self.kr @ (r @ sp.rotation.T))          # (3.3), (3.9): skew part via vee
        e_w = state.angular_velocity - sp.angular_velocity
        return r, e_p, e_v, e_r, e_w

    def _wrench(self, state: VehicleState, sp: Setpoint, extra_force, extra_torque) -> WrenchSetpoint:
        r, e_p, e_v, e_r, e_w = self.errors(state, sp)
        f_d = -self.kp * e_p - self.kv * e_v + self.mass * (sp.acceleration - np.array([0.0, 0.0, self.g]))
        f_d = f_d + extra_force(e_p)
        w = state.angular_velocity
        tau = (-sp.rotation.T @ e_r - self.kw @ e_w + self.inertia @ sp.angular_acceleration
               + np.cross(sp.angular_velocity, self.inertia @ w))
        tau = tau + extra_torque(sp.rotation.T @ e_r)
        return WrenchSetpoint(t=state.t, force=r.T @ f_d, torque=tau)

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        zero = lambda e: 0.0
        return self._wrench(state, sp, zero, zero)


class GeometricIntegral(Geometric):
    """(3.16)-(3.18) plus clamped integral action on e_p and on the body attitude error."""

    name = "geometric-int"

    def __init__(self, airframe: Airframe, ki_p: float = 6.0, ki_r: float = 0.4,
                 limit_p: float = 2.0, limit_r: float = 1.0, **gains):
        super().__init__(airframe, **gains)
        self.ki_p, self.ki_r = ki_p, ki_r
        self._ip = Integrator(limit=limit_p)
        self._ir = Integrator(limit=limit_r)
        self._t = 0.0

    def reset(self) -> None:
        self._ip.reset()
        self._ir.reset()

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        t = state.t
        return self._wrench(state, sp, lambda e: -self.ki_p * self._ip.step(t, e),
                            lambda e: -self.ki_r * self._ir.step(t, e))
