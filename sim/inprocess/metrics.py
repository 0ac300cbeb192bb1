"""Flight metrics of a recorded flight (the ``tiltsitl fly --json`` figures).

Sampled at the control ticks (100 Hz), truth against the setpoint of the same tick:
position error |p - p_d| (m); attitude error = rotation angle of R_d^T R (deg); ``final_*`` =
the largest error over the last second. Tilts are the servo outputs (deg); rotor speeds are taken
over the ticks in flight (armed and off the ground, z < -0.01 m). ``throttle_saturated`` is true
if an in-flight throttle command sat at the motor's 0 % or 100 %. ``stable`` means every state is
finite, the position error never exceeded 2 m, the attitude error never exceeded 90 deg and the
final position error is below 0.5 m. A flight with actuator faults also has the errors from the
first fault on (``pos_err_after_fault_max_m``, ...) and that fault's time (``fault_t_s``). A
flight whose law failed (``FlightLog.law_fault``) is not stable, has its figures over what was
flown, and its ``law_fault`` (time, reason, source line).
"""

from __future__ import annotations

import numpy as np

from autopilot.rotation import quat_to_rot, quats_to_rots
from params.errors import InternalError
from sim.model import tilts


def errors(position: np.ndarray, quaternion: np.ndarray, sp_position: np.ndarray,
           sp_rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample position error |p - p_d| (m) and attitude error angle(R_d^T R) (deg), the
    latter from ``0.5 (trace(R_d^T R) - 1)`` as :func:`autopilot.rotation.rotation_angle`
    (vectorized; inf where a state or setpoint is not finite)."""
    pos_err = np.linalg.norm(position - sp_position, axis=1)
    r = quats_to_rots(np.asarray(quaternion, dtype=float).reshape(-1, 4))
    r_d = np.asarray(sp_rotation, dtype=float).reshape(-1, 3, 3)
    c = 0.5 * (np.einsum("kij,kij->k", r_d, r) - 1.0)
    with np.errstate(invalid="ignore"):
        att_err = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
    finite = np.all(np.isfinite(r), axis=(1, 2)) & np.all(np.isfinite(r_d), axis=(1, 2))
    att_err[~finite] = np.inf
    return pos_err, att_err


def _summary(pos_err: np.ndarray, att_err: np.ndarray) -> dict:
    if not len(pos_err):                 # nothing flown (a law that failed on its first tick)
        return {"pos_err_max_m": np.inf, "pos_err_rms_m": np.inf, "att_err_max_deg": np.inf, "att_err_rms_deg": np.inf}
    return {"pos_err_max_m": float(pos_err.max()), "pos_err_rms_m": float(np.sqrt(np.mean(pos_err ** 2))),
            "att_err_max_deg": float(att_err.max()), "att_err_rms_deg": float(np.sqrt(np.mean(att_err ** 2)))}


def sitl_metrics(sim_log, autopilot_log, t_from: float = 0.0) -> dict:
    """Tracking errors of a SITL run: the physics' truth (``python -m sim --log``, float64 at
    the sensor rate) against the flight stack's setpoints (``python -m autopilot --log``) at each
    control tick from ``t_from`` on; plus the estimator's errors against the truth at the same
    ticks (``est_pos_err_rms_m``, ``est_att_err_rms_deg``, ...)."""
    t_sim = np.rint(np.asarray(sim_log["t"]) * 1e6).astype(np.int64)
    t_ap = np.rint(np.asarray(autopilot_log["t"]) * 1e6).astype(np.int64)
    keep = t_ap >= int(round(t_from * 1e6))
    idx = np.searchsorted(t_sim, t_ap[keep])
    if np.any(idx >= len(t_sim)) or np.any(t_sim[np.minimum(idx, len(t_sim) - 1)] != t_ap[keep]):
        raise InternalError("the two logs do not share their sample times")
    x = np.asarray(sim_log["x"])[idx]
    sp_pos = np.asarray(autopilot_log["setpoint_position"])[keep]
    sp_rot = np.asarray(autopilot_log["setpoint_rotation"])[keep]
    out = _summary(*errors(x[:, 0:3], x[:, 6:10], sp_pos, sp_rot))
    est_pos, est_att = errors(np.asarray(autopilot_log["position"])[keep], x[:, 6:10], x[:, 0:3],
                              np.array([quat_to_rot(q) for q in np.asarray(autopilot_log["quaternion"])[keep]]))
    out.update({"est_" + k: v for k, v in _summary(est_pos, est_att).items()})
    out["est_vel_err_rms_m_s"] = float(np.sqrt(np.mean(np.sum(
        (np.asarray(autopilot_log["velocity"])[keep] - x[:, 3:6]) ** 2, axis=1))))
    out["ticks"] = int(keep.sum())
    return out


def flight_metrics(log, wall_time_s: float | None = None) -> dict:
    p = log.params
    idx = log.control_indices()
    xs = log.x[idx]
    finite = bool(np.all(np.isfinite(log.x)))
    pos_err, att_err = errors(xs[:, 0:3], xs[:, 6:10], log.setpoint_position, log.setpoint_rotation)
    tilt = tilts(p, xs)
    speeds = xs[:, p.rotor_offset:p.rotor_offset + p.n_rotors]
    flying = log.armed & (xs[:, 2] < -0.01)
    thr = log.throttle_pct[flying]
    lo = np.array([r.motor.throttle_min_pct for r in p.airframe.rotors])
    hi = np.array([r.motor.throttle_max_pct for r in p.airframe.rotors])
    last = log.t_ctrl >= (log.t_ctrl[-1] if len(log.t_ctrl) else 0.0) - 1.0 + 1e-9
    out = {
        **_summary(pos_err, att_err),
        "tilt_max_deg": float(np.degrees(np.abs(tilt).max())) if p.n_tilts else 0.0,
        "rotor_speed_min_rad_s": float(speeds[flying].min()) if flying.any() else 0.0,
        "rotor_speed_max_rad_s": float(speeds[flying].max()) if flying.any() else 0.0,
        "throttle_saturated": bool(np.any(thr <= lo + 1e-9) or np.any(thr >= hi - 1e-9)),
        "final_pos_err_m": float(pos_err[last].max()) if last.any() else np.inf,
        "final_att_err_deg": float(att_err[last].max()) if last.any() else np.inf,
        "sim_time_s": float(log.t[-1]),
    }
    out["stable"] = bool(finite and out["pos_err_max_m"] < 2.0 and out["att_err_max_deg"] < 90.0
                         and out["final_pos_err_m"] < 0.5)
    if wall_time_s is not None:
        out["wall_time_s"] = float(wall_time_s)
    if log.law_fault is not None:
        out["stable"] = False
        out["law_fault"] = log.law_fault.as_dict()
    if log.faults:
        after = log.t_ctrl >= log.faults[0][0] - 1e-9
        out["fault_t_s"] = float(log.faults[0][0])
        out.update({k.replace("_err_", "_err_after_fault_", 1): v
                    for k, v in _summary(pos_err[after], att_err[after]).items()})
    return out
