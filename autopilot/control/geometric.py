"""Geometric control on SE(3), fully actuated case (thesis §3.1, Invernizzi & Lovera 2017a),
and the same law with integral action (``geometric-int``, the thesis' first future-work item).

Errors are actual - desired with the left attitude error (docs/architecture.md §5):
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

import numba as nb
import numpy as np

from autopilot.control.base import Integrator, SaturationAware
from autopilot.control.registry import Param, control_law
from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import JIT, cross, mat3_mul, mat3_vec, quat_to_rot_nb, vee
from params import Airframe


@nb.njit(**JIT)
def _geometric(q, p, v, w, p_d, v_d, acc_d, rd, wd, wdd, m, g, kp, kv, mats, int_p, int_r, ki_p, ki_r, out):
    """(3.16)-(3.18) (+ the integral terms of geometric-int) from the state (quaternion,
    position, velocity, body rates) and the setpoint; ``mats`` holds K_R, K_w and J. Writes
    f_c, tau_c and R_d^T e_R into ``out`` (9 numbers; a returned array costs its boxing). The
    errors and R are formed in here: one compiled call per tick."""
    kr = mats[0]
    kw = mats[1]
    inertia = mats[2]
    r = quat_to_rot_nb(q)
    e_p = p - p_d
    e_v = v - v_d
    f_d = -kp * e_p - kv * e_v + m * (acc_d - np.array([0.0, 0.0, g])) - ki_p * int_p   # (3.18)
    rd_t = rd.T
    e_r = vee(mat3_mul(kr, mat3_mul(r, rd_t)))                      # (3.3), (3.9)
    e_rb = mat3_vec(rd, e_r, True)
    tau = (-e_rb - mat3_vec(kw, w - wd) + mat3_vec(inertia, wdd) + cross(wd, mat3_vec(inertia, w))
           - ki_r * int_r)                                                                     # (3.17)
    f_c = mat3_vec(r, f_d, True)                                     # (3.16)
    for i in range(3):
        out[i] = f_c[i]
        out[3 + i] = tau[i]
        out[6 + i] = e_rb[i]


#: the gains of (3.16)-(3.18), thesis Table 3.1 (per unit mass for k_x, k_v)
GAINS = (
    Param("GEO_KP", 12.0, 0.0, 500.0, "1/s^2", "position gain k_x (thesis Table 3.1, per unit mass)", option="kp"),
    Param("GEO_KV", 8.0, 0.0, 500.0, "1/s", "velocity gain k_v (Table 3.1)", option="kv"),
    Param("GEO_KR", 0.4, 0.0, 50.0, "N m/rad", "attitude gain k_R (Table 3.1)", option="kr"),
    Param("GEO_KW", 0.15, 0.0, 50.0, "N m s/rad", "rate gain k_Omega (Table 3.1)", option="kw"),
)


@control_law("geometric", "geometric control, fully actuated case, thesis §3.1 (3.1)-(3.18), Table 3.1",
             parameters=GAINS, full_actuation=True)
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
        self._mats = np.ascontiguousarray(np.stack([self.kr, self.kw, self.inertia]))   # one kernel argument
        self._zero = np.zeros(3)

    def reset(self) -> None:
        pass

    def _wrench(self, state: VehicleState, sp: Setpoint, int_p, int_r, ki_p: float, ki_r: float):
        out = np.empty(9)
        _geometric(state.quaternion, state.position, state.velocity, state.angular_velocity, sp.position, sp.velocity,
                   sp.acceleration, sp.rotation, sp.angular_velocity, sp.angular_acceleration,
                   self.mass, self.g, self.kp, self.kv, self._mats, int_p, int_r, ki_p, ki_r, out)
        return WrenchSetpoint.of_vector(state.t, out[0:6]), out[6:9]

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        return self._wrench(state, sp, self._zero, self._zero, 0.0, 0.0)[0]


@control_law("geometric-int", "geometric control with integral action (thesis future work 1)",
             parameters=GAINS + (
                 Param("GEO_KI_P", 6.0, 0.0, 100.0, "1/s^3", "position integral gain", option="ki_p"),
                 Param("GEO_KI_R", 0.4, 0.0, 50.0, "N m/(rad s)", "attitude integral gain", option="ki_r")),
             full_actuation=True, allocation_feedback=True)
class GeometricIntegral(SaturationAware, Geometric):
    """(3.16)-(3.18) plus clamped integral action on e_p and on the body attitude error."""

    name = "geometric-int"

    def __init__(self, airframe: Airframe, ki_p: float = 6.0, ki_r: float = 0.4,
                 limit_p: float = 2.0, limit_r: float = 1.0, **gains):
        super().__init__(airframe, **gains)
        self.ki_p, self.ki_r = ki_p, ki_r
        self._ip = Integrator(limit=limit_p)
        self._ir = Integrator(limit=limit_r)
        self._last_erb = np.zeros(3)

    def reset(self) -> None:
        self._ip.reset()
        self._ir.reset()
        self._last_erb = np.zeros(3)

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        if not sp.armed:
            self.reset()                 # no integral wind-up while the motors are off
        # integrals advance with the errors of this sample (e_p, and R_d^T e_R from the last one)
        int_p = self._ip.step(state.t, state.position - sp.position, self._saturated)
        int_r = self._ir.step(state.t, self._last_erb, self._saturated)
        w, e_rb = self._wrench(state, sp, int_p, int_r, self.ki_p, self.ki_r)
        self._last_erb = e_rb
        return w
