"""The hover linearization of paper (15)-(17), from the belief airframe (analytic).

States x = [phi, theta, psi, p, q, r, z, v_z] (rad, rad/s, m, m/s; FRD / NED), inputs
u = [w_1 .. w_R, alpha_1 .. alpha_T] with w_i the *squared* rotor speeds (rad^2/s^2) and the tilt
angles (rad), as (17) has them. Around hover eta_dot = Omega, so

    d/dt [eta, Omega, z, v_z] = A x + B u,   A = [[0, I, 0, 0], [0, J^-1 D, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]],
    B = [[0], [J^-1 B1_LMN], [0], [B1_Fz / m]],

with B1 the allocation's input Jacobian at the hover trim (its rows L, M, N, Fz are (17)/(21)'s
B1 in FRD: the pitch, yaw and z rows change sign from the paper's z-up) and D the rate damping
(zero for the paper's model). The outputs of (17) are eta and z.
"""

from __future__ import annotations

import numpy as np

from autopilot.allocation import Allocator
from params import Airframe

STATES = ("phi", "theta", "psi", "p", "q", "r", "z", "v_z")


def hover_model(airframe: Airframe, allocator: Allocator) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of (17) at the allocator's hover trim."""
    j = np.asarray(airframe.inertia_kg_m2, float)
    jinv = np.linalg.inv(j)
    jac = allocator.input_jacobian()
    n_u = jac.shape[1]
    a = np.zeros((8, 8))
    a[0:3, 3:6] = np.eye(3)
    a[3:6, 3:6] = jinv @ np.diag(np.asarray(airframe.rate_damping_n_m_s, float))
    a[6, 7] = 1.0
    b = np.zeros((8, n_u))
    b[3:6] = jinv @ jac[3:6]
    b[7] = jac[2] / airframe.mass_kg
    return a, b


def input_names(airframe: Airframe) -> list[str]:
    return ([f"w{i + 1}^2" for i in range(airframe.n_rotors)]
            + [f"alpha{i + 1}" for i in airframe.tilting_rotors])
