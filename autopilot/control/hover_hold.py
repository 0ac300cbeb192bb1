"""A simple pose-hold PD law for fully actuated airframes (the harness' first controller).

Position: ``a = a_d + Kp (p_d - p) + Kd (v_d - v)``, force ``F_body = m R^T (a - g e3)`` from
(1.43). Attitude: the rotation-matrix error ``e_R = vee(R_d^T R - R^T R_d) / 2``, rate error
``e_w = w - R^T R_d w_d`` and ``tau = -K_R e_R - K_w e_w + w x J w`` (the gyroscopic term of
(1.52) cancelled). Gains are set from natural frequency and damping on the *belief* airframe.
It needs a full wrench (6 independent axes); an under-actuated airframe is refused.
"""

from __future__ import annotations

import numpy as np

from autopilot.control.registry import Param, control_law
from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import cross, vee
from params import Airframe, BadInput


@control_law("hover-hold", "simple PD pose hold (demo; the SITL's fallback on a fully actuated airframe)",
             parameters=(
                 Param("HH_POS_WN", 2.0, 0.1, 20.0, "rad/s", "position loop natural frequency", option="pos_wn"),
                 Param("HH_ATT_WN", 5.0, 0.1, 50.0, "rad/s", "attitude loop natural frequency", option="att_wn")),
             full_actuation=True, hover_fallback=True,
             build=lambda cls, ctx, **o: cls(ctx.airframe, ctx.allocator.rank, **o))
class HoverHold:
    """PD pose hold; ``update`` is pure apart from its construction-time constants."""

    name = "hover-hold"

    def __init__(self, airframe: Airframe, rank: int, pos_wn: float = 2.0, pos_zeta: float = 1.0,
                 att_wn: float = 5.0, att_zeta: float = 1.0):
        if rank < 6:
            raise BadInput(f"HoverHold needs a fully actuated airframe (effectiveness rank 6); "
                             f"{airframe.name!r} has rank {rank}")
        self.mass = airframe.mass_kg
        self.g = airframe.gravity_m_s2
        self.inertia = np.array(airframe.inertia_kg_m2)
        self.kp = pos_wn ** 2
        self.kd = 2.0 * pos_zeta * pos_wn
        self.kr = self.inertia * att_wn ** 2
        self.kw = self.inertia * 2.0 * att_zeta * att_wn

    def reset(self) -> None:
        pass

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        r = state.rotation
        acc = sp.acceleration + self.kp * (sp.position - state.position) + self.kd * (sp.velocity - state.velocity)
        acc = acc - np.array([0.0, 0.0, self.g])
        force = self.mass * (r.T @ acc)
        e_r = 0.5 * vee(sp.rotation.T @ r - r.T @ sp.rotation)
        w = state.angular_velocity
        e_w = w - r.T @ sp.rotation @ sp.angular_velocity
        torque = -self.kr @ e_r - self.kw @ e_w + cross(w, self.inertia @ w)
        return WrenchSetpoint(t=state.t, force=force, torque=torque)
