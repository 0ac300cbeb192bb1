"""Flight metrics of a recorded flight (the ``tiltsitl fly --json`` figures).

Sampled at the control ticks (100 Hz), truth against the setpoint of the same tick:
position error |p - p_d| (m); attitude error = rotation angle of R_d^T R (deg); ``final_*`` =
the largest error over the last second. Tilts are the servo outputs (deg); rotor speeds are taken
over the ticks in flight (armed and off the ground, z < -0.01 m). ``throttle_saturated`` is true
if an in-flight throttle command sat at the motor's 0 % or 100 %. ``stable`` means every state is
finite, the position error never exceeded 2 m, the attitude error never exceeded 90 deg and the
final position error is below 0.5 m.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.rotation import quat_to_rot
from sim.model import StateView


def flight_metrics(log, wall_time_s: float | None = None) -> dict:
    p = log.params
    idx = log.control_indices()
    xs = log.x[idx]
    finite = bool(np.all(np.isfinite(log.x)))
    pos_err = np.linalg.norm(xs[:, 0:3] - log.setpoint_position, axis=1)
    att_err = np.empty(len(idx))
    for k, x in enumerate(xs):
        c = 0.5 * (np.trace(log.setpoint_rotation[k].T @ quat_to_rot(x[6:10])) - 1.0)
        att_err[k] = math.degrees(math.acos(min(1.0, max(-1.0, c)))) if np.isfinite(c) else np.inf
    tilts = np.array([StateView(p, x).tilt for x in xs]).reshape(len(idx), p.n_tilts)
    speeds = xs[:, p.rotor_offset:p.rotor_offset + p.n_rotors]
    flying = log.armed & (xs[:, 2] < -0.01)
    thr = log.throttle_pct[flying]
    lo = np.array([r.motor.throttle_min_pct for r in p.airframe.rotors])
    hi = np.array([r.motor.throttle_max_pct for r in p.airframe.rotors])
    last = log.t_ctrl >= log.t_ctrl[-1] - 1.0 + 1e-9
    out = {
        "pos_err_max_m": float(pos_err.max()),
        "pos_err_rms_m": float(np.sqrt(np.mean(pos_err ** 2))),
        "att_err_max_deg": float(att_err.max()),
        "att_err_rms_deg": float(np.sqrt(np.mean(att_err ** 2))),
        "tilt_max_deg": float(np.degrees(np.abs(tilts).max())) if p.n_tilts else 0.0,
        "rotor_speed_min_rad_s": float(speeds[flying].min()) if flying.any() else 0.0,
        "rotor_speed_max_rad_s": float(speeds[flying].max()) if flying.any() else 0.0,
        "throttle_saturated": bool(np.any(thr <= lo + 1e-9) or np.any(thr >= hi - 1e-9)),
        "final_pos_err_m": float(pos_err[last].max()),
        "final_att_err_deg": float(att_err[last].max()),
        "sim_time_s": float(log.t[-1]),
    }
    out["stable"] = bool(finite and out["pos_err_max_m"] < 2.0 and out["att_err_max_deg"] < 90.0
                         and out["final_pos_err_m"] < 0.5)
    if wall_time_s is not None:
        out["wall_time_s"] = float(wall_time_s)
    return out
