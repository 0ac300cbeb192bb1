"""The paper's toolkit on a fully actuated airframe (the tilt-arm): its flight controller
linearized at hover, loop-at-a-time margins, and an uncertain loop for mu over the inertia
(thesis §4.2 varies the body inertia by +-20 %) and optionally the mass.

Linearization (design-time: the flight stack's law beside a rigid-body model): states
x = (p, v, theta, omega) -- NED position and velocity, the attitude as a rotation vector
(R = exp([theta]x) about hover level at yaw 0) and the body rates; the law's wrench request
w = (F, tau) (body FRD) is applied exactly (an over-actuated airframe's allocation realizes any
wrench near hover; actuator dynamics are left out, as the paper leaves them out of (17)):

    p' = v,  v' = g e3 + R F / m,  theta' = omega (at hover),  J omega' = tau - omega x J omega.

A_p = df/dx at the hover wrench and B = df/dw analytically, K = dw/dx by central differences
of ``controller.update`` at a hover set-point; the closed loop is A_p + B K. The law must be
static (no integrator or filter state): a stateful law is refused.

Actuators: by default the wrench follows the request through a first-order lag with the
motors' time constant (the thesis' 55 ms), w_act' = (w_cmd - w_act) / tau, six more states.
Without it a static PD on a double integrator keeps any positive gain scale, so no inertia or
mass change destabilizes (mu = 0); with it the loops have finite gain margins, which is what an
inertia error eats into. ``lag=False`` drops it (the paper's idealization).

Uncertainty: the true J_ii = J_ii_bar (1 + sigma delta_i) and m = m_bar (1 + sigma delta_m)
enter as 1/J_ii and 1/m of the rows omega' and v', through the LFT (20) (exact).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from autopilot.allocation import Allocator
from autopilot.analysis.lft import LftBuilder, UncertainLoop, stack
from autopilot.analysis.margins import Margins, state_space_margins
from autopilot.control import make_controller
from autopilot.messages import Setpoint, VehicleState
from params import Airframe, BadInput

STATES = ("x", "y", "z", "vx", "vy", "vz", "theta_x", "theta_y", "theta_z", "p", "q", "r")
WRENCH = ("F_x", "F_y", "F_z", "L", "M", "N")


def _state(x: np.ndarray, t: float) -> VehicleState:
    q = Rotation.from_rotvec(x[6:9]).as_quat()          # (x, y, z, w)
    return VehicleState(t=t, position=x[0:3], velocity=x[3:6], quaternion=np.array([q[3], q[0], q[1], q[2]]),
                        angular_velocity=x[9:12])


def _lag_of(airframe: Airframe) -> float:
    taus = {r.motor.time_constant_s for r in airframe.rotors}
    return max(taus)


def plant_and_gain(airframe: Airframe, controller: str, lag: bool = True, **options):
    """(A, B, K) with x' = A x + B u, u = K x the law's wrench request: the rigid body (and the
    actuator lag, its states after the 12 of the body)."""
    a, b, k = hover_linearization(airframe, controller, **options)
    if not lag:
        return a, b, k
    tau = _lag_of(airframe)
    aa = np.zeros((18, 18))
    aa[:12, :12] = a
    aa[:12, 12:] = b
    aa[12:, 12:] = -np.eye(6) / tau
    ba = np.zeros((18, 6))
    ba[12:] = np.eye(6) / tau
    return aa, ba, np.hstack([k, np.zeros((6, 6))])


def hover_linearization(airframe: Airframe, controller: str, h: float = 1e-6, **options):
    """(A_p, B, K): the rigid body about hover, its wrench input, the law's gain dw/dx."""
    j = np.asarray(airframe.inertia_kg_m2, float)
    if np.abs(j - np.diag(np.diag(j))).max() > 0.0:
        raise BadInput(f"{airframe.name!r}: the inertia must be diagonal for the per-axis uncertainty")
    m, g = airframe.mass_kg, airframe.gravity_m_s2
    law = make_controller(controller, airframe, Allocator(airframe), **options)
    sp = Setpoint(t=0.0, position=np.zeros(3))
    dt = 1.0 / 250.0
    steps = [0]

    def wrench(x):
        steps[0] += 1
        out = law.update(_state(x, steps[0] * dt), Setpoint(t=steps[0] * dt, position=np.zeros(3)))
        return np.concatenate([out.force, out.torque])
    x0 = np.zeros(12)
    probe = np.r_[0.01, -0.01, 0.01, np.zeros(9)]
    w1 = wrench(probe)
    if np.abs(wrench(probe) - w1).max() > 1e-9 * (1.0 + np.abs(w1).max()):
        raise BadInput(f"controller {controller!r} has internal state (its output changes for the same input); "
                         f"only static laws are linearized")
    del sp
    law.reset()
    w0 = wrench(x0)
    k = np.zeros((6, 12))
    for i in range(12):
        d = np.zeros(12)
        d[i] = h
        k[:, i] = (wrench(x0 + d) - wrench(x0 - d)) / (2 * h)
    a = np.zeros((12, 12))
    a[0:3, 3:6] = np.eye(3)
    a[6:9, 9:12] = np.eye(3)
    f0 = w0[0:3]                                   # the hover force request (body = world at hover)
    # d(R F)/d theta = -[F0]x (R = I + [theta]x)
    a[3:6, 6:9] = -np.array([[0.0, -f0[2], f0[1]], [f0[2], 0.0, -f0[0]], [-f0[1], f0[0], 0.0]]) / m
    b = np.zeros((12, 6))
    b[3:6, 0:3] = np.eye(3) / m
    b[9:12, 3:6] = np.linalg.inv(j)
    del g
    return a, b, k


def channel_margins(airframe: Airframe, controller: str, lag: bool = True, **options) -> list[Margins]:
    """Loop-at-a-time margins at each wrench request: L_i = -K_i (sI - A - B_~i K_~i)^-1 B_i."""
    a, b, k = plant_and_gain(airframe, controller, lag, **options)
    out = []
    for i, name in enumerate(WRENCH):
        others = [c for c in range(6) if c != i]
        a_i = a + b[:, others] @ k[others]
        out.append(state_space_margins(name, a_i, b[:, i], k[i]))
    return out


def uncertain_hover_loop(airframe: Airframe, controller: str, sigma: float, mass: bool = False, lag: bool = True,
                         **options) -> tuple[UncertainLoop, tuple[str, ...]]:
    """The closed loop A + B K with 1/J_ii (and 1/m) uncertain, as an ``UncertainLoop``."""
    a, b, k = plant_and_gain(airframe, controller, lag, **options)
    acl = a + b @ k
    n = acl.shape[0]
    j = np.diag(np.asarray(airframe.inertia_kg_m2, float))
    names = ("I_xx", "I_yy", "I_zz") + (("m",) if mass else ())
    nominal = np.concatenate([j, [airframe.mass_kg]]) if mass else j
    rows_w, rows_v = [9, 10, 11], [3, 4, 5]
    # the signals the uncertain divisions act on: torque = J_bar omega'_nom, force = m_bar v'_nom
    c = np.vstack([j[:, None] * acl[rows_w], airframe.mass_kg * acl[rows_v]])
    bld = LftBuilder(6, names, nominal, sigma)
    u = bld.inputs()
    acc_w = stack(*(bld.inverse(i, u[i]) for i in range(3)))
    acc_v = bld.inverse(3, u[3:6]) if mass else u[3:6].times(1.0 / airframe.mass_kg)
    gain = bld.build(stack(acc_w, acc_v))
    e = np.zeros((n, 6))
    e[rows_w + rows_v, range(6)] = 1.0
    rest = acl.copy()
    rest[rows_w + rows_v] = 0.0
    loop = UncertainLoop(rest + e @ gain.s22 @ c, e @ gain.s21, gain.s12 @ c, gain.s11, gain.params, gain.sizes)
    return loop, names
