"""The paper's uncertain tandem away from hover: its 13 parameters at a steady forward flight of the
truth, for μ across the envelope (``tiltsitl analyze envelope``).

At a trim of ``sim.trim.flight_trim`` (speed, attitude, rotor speeds, tilts, the airframe's
aerodynamics and the wind) the physics (``sim.dynamics.f``, without the gyroscopic and reaction
torques, as the paper's (10)) is linearized by central differences in the states and inputs of
(17): x = [phi, theta, psi, p, q, r, z, v_z] (the Euler angles' deviations from the trim's, the
body rates, the height and the vertical speed), u = [w_1^2 .. w_4^2, alpha_2, alpha_4] about the
trim's; in the paper's frame (z up: the pitch, yaw and z rows and columns change sign, the
moments M, N and the force F_z too). Then:

- A: the 8 x 8 state matrix (the hover's integrators, plus what the pitched attitude and the
  aerodynamics couple);
- B1 = diag(I_xx, I_yy, I_zz, m) B[p', q', r', v_z']: the moments and the vertical force per
  input, the paper's (17) at hover (``tests`` check it to 1e-6), and at a trim the same rows with
  the trim's rotor speeds (the paper's w_eq2, w_eq4 are the small rotors' squared trim speeds) and
  attitude (the small rotors' forward force has a vertical part when the body pitches);
- the first-order (Remark R1) B1_hat_i = p_i dB1/dp_i of parameters 5-13, by central differences
  of B1 over an airframe with that parameter moved (or, for w_eq2 and w_eq4, the operating
  point), entries below :data:`NOISE` of B1's largest set to 0; 1-4 (the inertias and the mass)
  stay B2's inverses, exact through (20), as the paper's.

The loop keeps the hover design: the controller K(s) (25) and the mixing T_u of the nominal hover
B1, fixed; what changes with speed is the plant it flies.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from autopilot.rotation import euler_to_quat
from params import Airframe
from sim.dynamics import f
from sim.model import initial_state, pack_input, pack_params, set_wind

#: entries of a B1_hat_i below this fraction of B1's largest are the central differences' round-off
#: (1e-9 of it at hover), set to 0 so that they add no rank (no LFT channel) of their own
NOISE = 1e-6
#: the state and row sign changes from body FRD to the paper's z-up frame
STATE_FLIP = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0, -1.0])
ROW_FLIP = np.diag([1.0, -1.0, -1.0, -1.0])


def with_parameters(af: Airframe, p) -> Airframe:
    """The tandem ``af`` with the paper's parameters ``p`` (13, the paper's order; w_eq2 and w_eq4,
    operating points, not airframe values, are ignored here): the inertias, the mass, the small
    rotors' Kt, arm, height and Kq, the big rotors' Kt, arm and Kq."""
    i_xx, i_yy, i_zz, m, k_fs, l_s, _, _, k_ds, k_fb, l_b, l_sh, k_db = (float(v) for v in p)
    j = np.array(af.inertia_kg_m2, float)
    j[0, 0], j[1, 1], j[2, 2] = i_xx, i_yy, i_zz
    rotors = []
    for i, r in enumerate(af.rotors):
        pos = np.array(r.position_m, float)
        if i in (1, 3):                                   # small: y = -+l_s, z = -l_sh
            pos[1], pos[2] = np.sign(pos[1]) * l_s, -l_sh
            rotors.append(dataclasses.replace(r, position_m=pos, thrust_coef_n_s2=k_fs, drag_coef_n_m_s2=k_ds))
        else:                                             # big: x = +-l_b
            pos[0] = np.sign(pos[0]) * l_b
            rotors.append(dataclasses.replace(r, position_m=pos, thrust_coef_n_s2=k_fb, drag_coef_n_m_s2=k_db))
    return dataclasses.replace(af, mass_kg=m, inertia_kg_m2=j, rotors=tuple(rotors))


def linear_model(af: Airframe, trim, w2_small=None, rel_step: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the physics of ``af`` about ``trim`` (a ``sim.trim.FlightTrim``), body FRD, the
    states and inputs of the module docstring; ``w2_small``: the small rotors' squared speeds of
    the operating point instead of the trim's (the paper's w_eq2, w_eq4)."""
    p = pack_params(af, gyroscopic=False, rotor_reaction=False)
    w2_0 = np.asarray(trim.rotor_speed_rad_s, float) ** 2
    if w2_small is not None:
        w2_0[[1, 3]] = w2_small
    u0 = np.concatenate([w2_0, np.asarray(trim.tilt_rad, float)])
    eta0 = np.array([trim.roll_rad, trim.pitch_rad, trim.heading_rad])
    vel0 = trim.velocity_ned
    u_in = pack_input(p, trim.throttle_pct, trim.tilt_rad)
    set_wind(p, u_in, trim.wind_ned_m_s)
    n_r = af.n_rotors

    def deriv(xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        eta, om = eta0 + xs[0:3], xs[3:6]
        x = initial_state(p, position=(0.0, 0.0, -10.0 + xs[6]), quaternion=euler_to_quat(*eta),
                          velocity=vel0 + np.array([0.0, 0.0, xs[7]]), angular_velocity=om,
                          rotor_speed=np.sqrt(us[:n_r]), tilt=us[n_r:])
        xd = f(0.0, x, u_in, p)
        phi, theta = eta[0], eta[1]
        t = np.array([[1.0, np.sin(phi) * np.tan(theta), np.cos(phi) * np.tan(theta)],
                      [0.0, np.cos(phi), -np.sin(phi)],
                      [0.0, np.sin(phi) / np.cos(theta), np.cos(phi) / np.cos(theta)]])
        return np.concatenate([t @ om, xd[10:13], [vel0[2] + xs[7]], [xd[5]]])

    x0 = np.zeros(8)
    a = np.zeros((8, 8))
    for k in range(8):
        d = np.zeros(8)
        d[k] = rel_step
        a[:, k] = (deriv(x0 + d, u0) - deriv(x0 - d, u0)) / (2 * rel_step)
    b = np.zeros((8, u0.size))
    for k in range(u0.size):
        h = rel_step * (u0[k] if k < n_r else 1.0)
        d = np.zeros(u0.size)
        d[k] = h
        b[:, k] = (deriv(x0, u0 + d) - deriv(x0, u0 - d)) / (2 * h)
    return a, b


def _b1(af: Airframe, trim, p, w2_small) -> np.ndarray:
    """B1 (paper frame) of ``af`` with the parameters ``p`` about ``trim``."""
    a, b = linear_model(with_parameters(af, p), trim, w2_small)
    scale = np.diag([p[0], p[1], p[2], p[3]])
    return ROW_FLIP @ scale @ b[[3, 4, 5, 7]]


def uncertain_plant(af: Airframe, trim, p_bar, rel_step: float = 1e-6) -> tuple:
    """(A, B1_bar, {i: B1_hat_i}, p_at_trim) of the paper's model at ``trim`` (module docstring);
    ``p_bar`` the hover's 13 nominal values (w_eq2, w_eq4 replaced by the trim's)."""
    p = np.array(p_bar, float)
    p[6], p[7] = np.asarray(trim.rotor_speed_rad_s, float)[[1, 3]] ** 2
    a, _ = linear_model(with_parameters(af, p), trim, p[[6, 7]])
    a = STATE_FLIP @ a @ STATE_FLIP
    b_bar = _b1(af, trim, p, p[[6, 7]])
    hats = {}
    for i in range(4, 13):
        up, dn = p.copy(), p.copy()
        up[i] *= 1.0 + rel_step
        dn[i] *= 1.0 - rel_step
        h = (_b1(af, trim, up, up[[6, 7]]) - _b1(af, trim, dn, dn[[6, 7]])) / (2.0 * rel_step)
        h[np.abs(h) < NOISE * np.abs(b_bar).max()] = 0.0       # the differences' round-off: no block of its own
        hats[i] = h
    return a, b_bar, hats, p


__all__ = ["ROW_FLIP", "STATE_FLIP", "linear_model", "uncertain_plant", "with_parameters"]
