"""Static feedback linearization with integral action (thesis §2.2).

With the constant mixer W of (1.61) the reduced model (1.52) reads
``[pddot; wdot] = f + J_R W f_u`` (2.43)-(2.44); the law (2.45) inverts it:

    f_u = W^+ J_R^-1 ([pddot_r; wdot_r] - f),   J_R = blkdiag(R / m, J^-1)

i.e. the wrench request ``F = m R^T (pddot_r - g e3)``, ``M = J wdot_r + w x J w`` for the
allocation (the ``w x J w`` of (1.52) that (2.43) drops is kept, docs/architecture.md §6). Errors
are desired - actual (docs/architecture.md §5):

    pddot_r = pddot_d + K_p1 (v_d - v) + K_p2 (p_d - p) + K_p3 int(p_d - p)          (2.47)
    wdot_r  = wdot_d + K_w1 (w_d - w) + K_w2 e_R + K_w3 int(e_R)                    (2.48)
    e_R = 1/2 [R^T R_d - R_d^T R]^v                                                 (2.23)

Gains from the closed-loop roots (2.57) p = -0.3, -0.5, -1.5 and (2.58) r = -0.1, -3, -7:
K_p = (2.3, 1.35, 0.225), K_w = (10.1, 22.0, 2.1).
"""

from __future__ import annotations

from typing import Sequence

import numba as nb
import numpy as np

from autopilot.control.base import Integrator, SaturationAware, gains_from_roots
from autopilot.control.registry import Param, control_law
from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import JIT, vee
from params import Airframe


@nb.njit(**JIT)
def _fl(r, w, e_p, e_v, acc_d, rd, wd, wdd, int_p, int_r, kp, kw, m, g, inertia, out):
    """(2.45)-(2.48): the wrench request; writes F, M and e_R into ``out`` (9 numbers: a
    returned array costs its boxing)."""
    e_r = 0.5 * vee(r.T @ rd - rd.T @ r)                            # (2.23), desired - actual
    acc_r = acc_d + kp[0] * e_v + kp[1] * e_p + kp[2] * int_p       # (2.47)
    wdot_r = wdd + kw[0] * (wd - w) + kw[1] * e_r + kw[2] * int_r   # (2.48)
    force = m * (r.T @ (acc_r - np.array([0.0, 0.0, g])))
    torque = inertia @ wdot_r + np.cross(w, inertia @ w)
    for i in range(3):
        out[i] = force[i]
        out[3 + i] = torque[i]
        out[6 + i] = e_r[i]


@control_law("fl", "feedback linearization with integral action, thesis §2.2 (2.45)-(2.58)", parameters=(
    Param("FL_P_ROOT1", -0.3, -50.0, -0.01, "1/s", "position loop closed-loop root 1 ((2.57))", "position_roots", 0),
    Param("FL_P_ROOT2", -0.5, -50.0, -0.01, "1/s", "position loop closed-loop root 2", "position_roots", 1),
    Param("FL_P_ROOT3", -1.5, -50.0, -0.01, "1/s", "position loop closed-loop root 3", "position_roots", 2),
    Param("FL_A_ROOT1", -0.1, -100.0, -0.01, "1/s", "attitude loop closed-loop root 1 ((2.58))", "attitude_roots", 0),
    Param("FL_A_ROOT2", -3.0, -100.0, -0.01, "1/s", "attitude loop closed-loop root 2", "attitude_roots", 1),
    Param("FL_A_ROOT3", -7.0, -100.0, -0.01, "1/s", "attitude loop closed-loop root 3", "attitude_roots", 2),
), full_actuation=True, allocation_feedback=True)
class FeedbackLinearization(SaturationAware):
    name = "fl"

    def __init__(self, airframe: Airframe, position_roots: Sequence[float] = (-0.3, -0.5, -1.5),
                 attitude_roots: Sequence[float] = (-0.1, -3.0, -7.0), limit_p: float = 20.0,
                 limit_r: float = 20.0):
        self.mass = airframe.mass_kg
        self.g = airframe.gravity_m_s2
        self.inertia = np.array(airframe.inertia_kg_m2)
        self.kp = gains_from_roots(position_roots)
        self.kw = gains_from_roots(attitude_roots)
        self._ip = Integrator(limit=limit_p)
        self._ir = Integrator(limit=limit_r)
        self._kp = np.array(self.kp)
        self._kw = np.array(self.kw)
        self._last_er = np.zeros(3)

    def reset(self) -> None:
        self._ip.reset()
        self._ir.reset()
        self._last_er = np.zeros(3)

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        if not sp.armed:
            self.reset()                 # no integral wind-up while the motors are off
        e_p = sp.position - state.position
        int_p = self._ip.step(state.t, e_p, self._saturated)
        int_r = self._ir.step(state.t, self._last_er, self._saturated)
        out = np.empty(9)
        _fl(state.rotation, np.ascontiguousarray(state.angular_velocity, dtype=float), e_p,
            sp.velocity - state.velocity, sp.acceleration, np.ascontiguousarray(sp.rotation, dtype=float),
            sp.angular_velocity, sp.angular_acceleration, int_p, int_r, self._kp, self._kw,
            self.mass, self.g, self.inertia, out)
        self._last_er = out[6:9]
        return WrenchSetpoint.of_vector(state.t, out[0:6])
