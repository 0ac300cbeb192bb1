"""Geometric control of an under-actuated multirotor on SE(3) (``geometric-quad``): the law a quad-x
flies (Lee, Leok & McClamroch 2010), beside the thesis' fully actuated one (§3.1, ``geometric``).

Not in the seeds: the thesis' geometric law (3.16)-(3.18) asks for the whole force f_c in the
body, which a vehicle with every rotor along one axis cannot produce. Here the desired force is
the thesis' (3.18), f_d = -K_p e_p - K_v e_v + m (vdot_d - g e3) (world NED), but only its
component along the body's thrust axis is asked for, and the attitude follows it:

    b3_d = -f_d / |f_d|                      (the body z axis, FRD: down, against the thrust)
    b2_d = b3_d x b1_c / |b3_d x b1_c|,  b1_d = b2_d x b3_d,   b1_c = (cos psi_d, sin psi_d, 0)
    f    = (R^T f_d)_z e3                    (the thrust: f_d projected on the actual axis)
    e_R  = 1/2 vee(R_d^T R - R^T R_d),  e_w = w                           (Lee's errors)
    tau  = -K_R e_R - K_w e_w + w x J w

psi_d is the setpoint's heading; its roll and pitch are not flown (they follow from the force:
the under-actuated vehicle's price). The setpoint's body rates are not fed forward (e_w = w):
the streamed references are smooth at these bandwidths.

Gains from the *belief* airframe's mass and inertia (so that each airframe file gets its own, as
the quad-x of ``params/airframes/quadx.toml``): K_p = m w_p^2, K_v = 2 zeta_p w_p m (the position
loop a second-order one of natural frequency w_p, damping zeta_p), K_R = J w_R^2, K_w =
2 zeta_R w_R J (diagonal J; each attitude axis likewise about hover).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.registry import Param, control_law
from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import quat_to_rot, vee
from params import Airframe

GAINS = (
    Param("GQ_WP", 2.5, 0.1, 20.0, "rad/s", "position loop natural frequency w_p", option="w_p"),
    Param("GQ_ZP", 0.9, 0.1, 3.0, "", "position loop damping ratio zeta_p", option="zeta_p"),
    Param("GQ_WR", 15.0, 1.0, 100.0, "rad/s", "attitude loop natural frequency w_R", option="w_r"),
    Param("GQ_ZR", 0.8, 0.1, 3.0, "", "attitude loop damping ratio zeta_R", option="zeta_r"),
)


@control_law("geometric-quad", "geometric control of an under-actuated multirotor (Lee et al. 2010): thrust "
             "along the body axis, attitude from the desired force", parameters=GAINS)
class GeometricQuad:
    """Lee, Leok & McClamroch's geometric tracking control with the gains of the module docstring."""

    name = "geometric-quad"

    def __init__(self, airframe: Airframe, w_p: float = 2.5, zeta_p: float = 0.9, w_r: float = 15.0,
                 zeta_r: float = 0.8):
        m = airframe.mass_kg
        j = np.diag(np.asarray(airframe.inertia_kg_m2, float))
        self.mass, self.g = m, airframe.gravity_m_s2
        self.inertia = np.asarray(airframe.inertia_kg_m2, float)
        self.kp, self.kv = m * w_p ** 2, 2.0 * zeta_p * w_p * m
        self.kr, self.kw = j * w_r ** 2, 2.0 * zeta_r * w_r * j

    def reset(self) -> None:
        pass

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        r = quat_to_rot(state.quaternion)
        f_d = (-self.kp * (state.position - sp.position) - self.kv * (state.velocity - sp.velocity)
               + self.mass * (sp.acceleration - np.array([0.0, 0.0, self.g])))
        n = float(np.linalg.norm(f_d))
        b3 = -f_d / n if n > 1e-9 else r[:, 2]
        rs = sp.rotation
        psi = math.atan2(rs[1, 0], rs[0, 0])
        b2 = np.cross(b3, np.array([math.cos(psi), math.sin(psi), 0.0]))
        nb2 = float(np.linalg.norm(b2))
        b2 = b2 / nb2 if nb2 > 1e-9 else r[:, 1]
        rd = np.column_stack([np.cross(b2, b3), b2, b3])
        e_r = 0.5 * vee(rd.T @ r - r.T @ rd)
        w = state.angular_velocity
        tau = -self.kr * e_r - self.kw * w + np.cross(w, self.inertia @ w)
        return WrenchSetpoint(t=state.t, force=np.array([0.0, 0.0, float((r.T @ f_d)[2])]), torque=tau)
