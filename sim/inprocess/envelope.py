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

The loop keeps the hover design: the controller K(s) (25) and the mixing of the nominal hover,
fixed; what changes with speed is the plant it flies. Two mixings: the paper's T_u (§4.4, the
minimum-norm inverse of B1 in its mixed units, squared speeds and radians) and the flight stack's
allocation (``autopilot.allocation``, the thesis' mixer (1.65)-(1.69) in force units) linearized
at the trim (:func:`allocation_mixing`).

:func:`envelope` sweeps the speeds: per speed and actuator setting (ideal, or the file's motor lags
and servos, ``actuator_dynamics``) the certified k (1 / the peak of mu's upper bound), a
destabilizing delta (``robustness.mu_sweep``) verified by the eigenvalues of the closed loop built
directly at it (not through the LFT), and the mu-sensitivities (29) at the peak frequency.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from concurrent.futures import ProcessPoolExecutor, as_completed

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


#: the mixings of :func:`envelope`: the paper's T_u, or the flight stack's allocation linearized
MIXINGS = ("paper", "allocation")
#: the actuator settings: none between the mixing and B1, or the airframe file's
ACTUATORS = ("ideal", "modelled")


def allocation_mixing(af: Airframe, trim, command: bool) -> np.ndarray:
    """T (6 x 4, paper frame): the flight stack's allocation (``autopilot.allocation.Allocator`` of
    the file's airframe, the thesis' mixer (1.65)-(1.69): a minimum-norm solve in force units)
    linearized at the trim's wrench by central differences, d(w_1^2 .. w_4^2, alpha_2, alpha_4) /
    d(L, M, N, F_z), the force (F_x, F_y) held. ``command``: the tilts as the servos are commanded
    (the allocation divides by their DC gain, which the modelled servo multiplies back), else as
    achieved. At hover B1 T = I to the differences' round-off (``tests``)."""
    from autopilot.allocation import Allocator

    alloc = Allocator(af)
    w0 = alloc.wrench_from_actuators(np.asarray(trim.rotor_speed_rad_s, float), np.asarray(trim.tilt_rad, float))

    def u(w):
        a = alloc.allocate(w)
        return np.concatenate([a.rotor_speed_rad_s ** 2, a.servo_command_rad if command else a.tilt_rad])
    t = np.zeros((6, 4))
    for col, k in enumerate((3, 4, 5, 2)):                   # L, M, N, F_z of the body wrench
        h = 1e-4 * max(1.0, abs(w0[k]))
        d = np.zeros(6)
        d[k] = h
        t[:, col] = (u(w0 + d) - u(w0 - d)) / (2.0 * h)
    return t @ ROW_FLIP                                     # the paper's (L, M, N, F_z) z up


@functools.lru_cache(maxsize=2)
def _designs(af: Airframe):
    """The hover design K(s) (25) of ``af``, once per worker."""
    from autopilot.control.loopshaping import LoopShaping
    return LoopShaping(af).designs


def _hover_design(af: Airframe):
    """(the 13 nominal parameters at hover, the paper's T_u of their B1)."""
    from autopilot.allocation import Allocator, input_decoupling_matrix
    from autopilot.analysis.uncertain import b1_matrix, paper_parameters

    p_bar = paper_parameters(af, Allocator(af))
    return p_bar, input_decoupling_matrix(b1_matrix(p_bar))


def _sensitivity(lp, w_peak: float, sigma: float, eps: float = 0.5) -> np.ndarray:
    """(29) at the peak frequency: (mu(a M11(j w_peak)) - mu(M11(j w_peak))) / (eps sigma), a = 1 + eps
    on each block's rows. The paper's (29) takes the peak over frequency of each; by the envelope
    theorem the peak's change is the change at the peak frequency to first order: one bound per
    parameter instead of a search (``analyze sensitivity`` does the search). At eps = 0.5 on the
    paper's narrow 4.4 rad/s peak the two differ by up to 25 % (l_sh: 0.69 here, 0.88 searched;
    ``tests``); where two peaks are close (the paper's mixing at hover: 4.4 and 0.87 rad/s within
    1 %), the ranking is that of the higher one."""
    from autopilot.analysis.mu import MuProblem, real_blocks

    pr = MuProblem(real_blocks(lp.sizes), tol=1e-3)
    base = pr.upper(lp.m11(w_peak))
    out = []
    for j in range(len(lp.sizes)):
        a = np.ones(len(lp.sizes))
        a[j] = 1.0 + eps
        out.append((pr.upper(lp.scaled(a).m11(w_peak), warm=base).value - base.value) / (eps * sigma))
    return np.array(out)


def envelope_point(af: Airframe, trim, actuators: str, mixing: str, sigma: float, freqs, seed: int) -> dict:
    """One row of :func:`envelope`: the hover design flown at ``trim`` (module docstring)."""
    from autopilot.analysis.robustness import mu_sweep, spectral_abscissa
    from autopilot.analysis.uncertain import UncertainTandem, actuator_dynamics

    p_bar, t_paper = _hover_design(af)
    a, b1, hats, p = uncertain_plant(af, trim, p_bar)
    t_u = t_paper if mixing == "paper" else allocation_mixing(af, trim, command=actuators == "modelled")
    ut = UncertainTandem(p, _designs(af), sigma, plant=(a, b1, hats), t_u=t_u)
    act = actuator_dynamics(af) if actuators == "modelled" else None
    freqs = np.asarray(freqs, float)
    lp = ut.loop(actuators=act).channel_balanced(freqs)        # the same mu, a better-posed problem
    row = {"speed_m_s": trim.speed_m_s, "actuators": actuators, "mixing": mixing, "pitch_deg":
           math.degrees(trim.pitch_rad), "tilt_deg": [math.degrees(x) for x in trim.tilt_rad],
           "n_states": int(lp.a0.shape[0])}
    worst, ev = spectral_abscissa(lp.a0)
    if worst >= 0.0:
        # no margin to measure: delta = 0 is already destabilizing (k = 0)
        return dict(row, nominal_unstable=[ev.real, ev.imag], k_certified=0.0, peak_frequency_rad_s=None,
                    k_unstable=0.0, delta=[0.0] * 13, eig_at_delta=[ev.real, ev.imag], eig_direct=[ev.real, ev.imag],
                    mu_sensitivity=None, ranking_mu=None)
    sw = mu_sweep(lp, freqs, np.random.default_rng(seed), lower=False, k_max=(1.0 - 1e-9) / sigma, refine=3,
                  lower_starts=2, vertex_tol=2e-2, grid_tol=1e-2, vertex_below=0.7)
    des = sw.destabilizing
    row.update(nominal_unstable=None, k_certified=sw.k_certified, peak_frequency_rad_s=sw.peak_freq)
    if des is None:
        row.update(k_unstable=None, delta=None, eig_at_delta=None, eig_direct=None)
    else:
        # the verification: the closed loop built from the plant at delta, not the LFT's
        _, ev_d = spectral_abscissa(ut.closed_loop(des.delta, actuators=act))
        row.update(k_unstable=des.k, delta=des.delta.tolist(), eig_at_delta=[des.eig.real, des.eig.imag],
                   eig_direct=[ev_d.real, ev_d.imag])
    sen = _sensitivity(lp, sw.peak_freq, sigma)
    return dict(row, mu_sensitivity=sen.tolist(), ranking_mu=[int(i) + 1 for i in np.argsort(-sen)])


def _point_worker(job) -> dict:
    from sim.inprocess.analysis import single_thread

    with single_thread():
        return envelope_point(*job)


def envelope(af: Airframe, speeds, attitude: str = "pitch", actuators=ACTUATORS, mixing: str = "paper",
             sigma: float = 0.1, points: int = 12, jobs: int = 2, seed: int = 0, progress: bool = True) -> dict:
    """mu across the envelope (module docstring): the trims at ``speeds`` (``sim.trim.flight_trim``,
    ``attitude`` policy, still air), then one :func:`envelope_point` per speed and actuator setting,
    on ``jobs`` worker processes (1: in this one). A JSON-ready dict: the rows (speed-major), the
    speeds without a trim and why."""
    from autopilot.analysis.robustness import default_frequencies
    from sim.trim import trim_sweep
    from sim.model import pack_params
    from sim.progress import Progress

    _hover_design(af)                                   # a BadInput for an airframe that is not the tandem's layout
    trims, missing = trim_sweep(pack_params(af), speeds, 0.0, 0.0, (0.0, 0.0, 0.0), attitude)
    freqs = default_frequencies(points)
    tasks = [(af, t, a, mixing, sigma, freqs, seed) for t in trims for a in actuators]
    rows = [None] * len(tasks)
    with Progress("mu envelope", len(tasks), "point", enabled=progress) as bar:
        if jobs <= 1:
            for i, job in enumerate(tasks):
                rows[i] = envelope_point(*job)
                bar.update()
        else:
            # the modelled points (more states: the longer problems) first, so no long one is last
            order = sorted(range(len(tasks)), key=lambda i: tasks[i][2] != "modelled")
            with ProcessPoolExecutor(max_workers=jobs) as ex:
                futures = {ex.submit(_point_worker, tasks[i]): i for i in order}
                for fut in as_completed(futures):
                    rows[futures[fut]] = fut.result()
                    bar.update()
    return {"airframe": af.name, "attitude": attitude, "mixing": mixing, "sigma_c": sigma,
            "frequencies_rad_s": freqs.tolist(), "drag_n_s2_m2": [float(v) for v in af.aero.parasitic_drag_n_s2_m2],
            "aero": af.aero_active, "rows": rows, "no_trim": [{"speed_m_s": v, "why": w} for v, w in missing]}


__all__ = ["ACTUATORS", "MIXINGS", "ROW_FLIP", "STATE_FLIP", "allocation_mixing", "envelope", "envelope_point",
           "linear_model", "uncertain_plant", "with_parameters"]
