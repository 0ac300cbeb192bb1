"""The hover linearization of the *nonlinear* physics (``sim.dynamics.f``) by central differences,
beside the analytic (17) of ``autopilot.analysis.linear_model`` (design-time: both sides).

Same states and inputs as the analytic model: x = [phi, theta, psi, p, q, r, z, v_z] (Z-Y-X
Euler angles of the attitude), u = [w_1 .. w_R (squared speeds), tilts]; the rotor speeds and
the servo angles are set directly in the state (their own dynamics are not part of (17)); the
other states stay at the trim (hover at rest, 10 m up). Without the gyroscopic and reaction
torques, as the paper's simplified (10). :func:`compare_hover_models` puts the two side by side
(``tiltsitl analyze linearize``).
"""

from __future__ import annotations

import numpy as np

from autopilot.allocation import Allocator
from autopilot.rotation import euler_to_quat
from params import Airframe
from sim.dynamics import f
from sim.model import initial_state, pack_input, pack_params


def numerical_hover_model(airframe: Airframe, allocator: Allocator,
                          rel_step: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    p = pack_params(airframe, gyroscopic=False, rotor_reaction=False)
    trim = allocator.trim
    w2_0 = trim.rotor_speed_rad_s ** 2
    tilt_0 = np.asarray(trim.tilt_rad, float)
    n_r, n_t = airframe.n_rotors, airframe.n_tilts
    u_in = pack_input(p, trim.throttle_pct, tilt_0)

    def deriv(xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        eta, om, z, vz = xs[0:3], xs[3:6], xs[6], xs[7]
        x = initial_state(p, position=(0.0, 0.0, -10.0 + z), quaternion=euler_to_quat(*eta),
                          velocity=(0.0, 0.0, vz), angular_velocity=om,
                          rotor_speed=np.sqrt(us[:n_r]), tilt=us[n_r:])
        xd = f(0.0, x, u_in, p)
        # eta_dot from the body rates by (1.26)'s inverse; at hover it is Omega
        phi, theta = eta[0], eta[1]
        t = np.array([[1.0, np.sin(phi) * np.tan(theta), np.cos(phi) * np.tan(theta)],
                      [0.0, np.cos(phi), -np.sin(phi)],
                      [0.0, np.sin(phi) / np.cos(theta), np.cos(phi) / np.cos(theta)]])
        return np.concatenate([t @ om, xd[10:13], [vz], [xd[5]]])

    x0 = np.zeros(8)
    u0 = np.concatenate([w2_0, tilt_0])
    a = np.zeros((8, 8))
    for k in range(8):
        h = rel_step
        d = np.zeros(8)
        d[k] = h
        a[:, k] = (deriv(x0 + d, u0) - deriv(x0 - d, u0)) / (2 * h)
    b = np.zeros((8, n_r + n_t))
    for k in range(n_r + n_t):
        h = rel_step * (u0[k] if k < n_r else 1.0)
        d = np.zeros(n_r + n_t)
        d[k] = h
        b[:, k] = (deriv(x0, u0 + d) - deriv(x0, u0 - d)) / (2 * h)
    return a, b


def compare_hover_models(airframe: Airframe) -> dict:
    """The analytic hover model (17) and the numerical Jacobian of the physics, and their largest
    differences (absolute; for B also relative to max |B|), as a JSON-ready dict."""
    from autopilot.analysis.linear_model import STATES, hover_model, input_names

    al = Allocator(airframe)
    a, b = hover_model(airframe, al)
    an, bn = numerical_hover_model(airframe, al)
    scale = max(float(np.abs(b).max()), 1e-300)
    return {"airframe": airframe.name, "states": list(STATES), "inputs": input_names(airframe), "A": a.tolist(),
            "B": b.tolist(), "A_numerical": an.tolist(), "B_numerical": bn.tolist(),
            "max_abs_diff_A": float(np.abs(a - an).max()), "max_abs_diff_B": float(np.abs(b - bn).max()),
            "max_rel_diff_B": float(np.abs(b - bn).max() / scale)}
