"""Flight metrics of a recorded flight (the ``tiltsitl fly --json`` figures).

Sampled at the control ticks (100 Hz), truth against the setpoint of the same tick:
position error |p - p_d| (m); attitude error = rotation angle of R_d^T R (deg); ``final_*`` =
the largest error over the last second. Tilts are the servo outputs (deg); rotor speeds are taken
over the ticks in flight (armed and off the ground, z < -0.01 m). ``throttle_saturated`` is true
if an in-flight throttle command sat at the motor's 0 % or 100 %. A flight with actuator faults
also has the errors from the first fault on (``pos_err_after_fault_max_m``, ...) and that fault's
time (``fault_t_s``). A flight whose law failed (``FlightLog.law_fault``) has its figures over what
was flown, and its ``law_fault`` (time, reason, source line).

The verdict (:func:`judge`, ``docs/verdicts.md``) against the scenario's tracking bounds
(``autopilot.references.Bounds``; a campaign's own criteria in a campaign):

- ``lost``: the flight did not end in the air or on its path at all: a state stopped being
  finite or the position error passed :data:`DIVERGED_M` (divergence), the vehicle hit the ground
  while its setpoint was more than :data:`IMPACT_SETPOINT_M` above it after having flown (ground
  impact), or the law failed. ``lost`` gives the first such event: its reason and time.
- ``degraded``: every state finite, nothing lost, but a bound exceeded: ``exceeded`` lists each
  (bound, limit, value, by how much, from when: the first tick over the limit).
- ``stable``: all bounds held. ``stable`` (the boolean) is ``verdict == "stable"``.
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


def sitl_metrics(sim_log, autopilot_log, t_from: float = 0.0, bounds=None) -> dict:
    """Tracking errors of a SITL run: the physics' truth (``python -m sim --log``, float64 at
    the sensor rate) against the flight stack's setpoints (``python -m autopilot --log``) at each
    control tick from ``t_from`` on; plus the estimator's errors against the truth at the same
    ticks (``est_pos_err_rms_m``, ``est_att_err_rms_deg``, ...); with ``bounds`` (the scenario's)
    the verdict of those ticks (:func:`judge`)."""
    t_sim = np.rint(np.asarray(sim_log["t"]) * 1e6).astype(np.int64)
    t_ap = np.rint(np.asarray(autopilot_log["t"]) * 1e6).astype(np.int64)
    keep = t_ap >= int(round(t_from * 1e6))
    idx = np.searchsorted(t_sim, t_ap[keep])
    if np.any(idx >= len(t_sim)) or np.any(t_sim[np.minimum(idx, len(t_sim) - 1)] != t_ap[keep]):
        raise InternalError("the two logs do not share their sample times")
    x = np.asarray(sim_log["x"])[idx]
    sp_pos = np.asarray(autopilot_log["setpoint_position"])[keep]
    sp_rot = np.asarray(autopilot_log["setpoint_rotation"])[keep]
    pos_err, att_err = errors(x[:, 0:3], x[:, 6:10], sp_pos, sp_rot)
    out = _summary(pos_err, att_err)
    t = t_ap[keep] * 1e-6
    last = t >= (t[-1] if len(t) else 0.0) - 1.0 + 1e-9
    out["final_pos_err_m"] = float(pos_err[last].max()) if last.any() else np.inf
    out["final_att_err_deg"] = float(att_err[last].max()) if last.any() else np.inf
    est_pos, est_att = errors(np.asarray(autopilot_log["position"])[keep], x[:, 6:10], x[:, 0:3],
                              np.array([quat_to_rot(q) for q in np.asarray(autopilot_log["quaternion"])[keep]]))
    out.update({"est_" + k: v for k, v in _summary(est_pos, est_att).items()})
    out["est_vel_err_rms_m_s"] = float(np.sqrt(np.mean(np.sum(
        (np.asarray(autopilot_log["velocity"])[keep] - x[:, 3:6]) ** 2, axis=1))))
    out["ticks"] = int(keep.sum())
    if bounds is not None:
        out.update(judge(t, x, pos_err, att_err, sp_pos, bounds))
    return out


#: a position error this large (m) is a divergence: the vehicle has flown off, whatever it does next
DIVERGED_M = 50.0
#: on the ground (z >= -GROUND_Z_M, NED, flat ground at z = 0) with the setpoint this far (m) above it
IMPACT_SETPOINT_M = 0.5
GROUND_Z_M = 0.005
_AIRBORNE_Z_M = 0.1                      #: having flown: once above this height (m)


def _lost(t: np.ndarray, xs: np.ndarray, pos_err: np.ndarray, sp_z: np.ndarray, law_fault) -> dict | None:
    """The first event that loses the flight (see the module docstring), or None."""
    events = []
    bad = ~np.all(np.isfinite(xs), axis=1)
    if bad.any():
        events.append((float(t[np.argmax(bad)]), "diverged: a state is not finite"))
    far = pos_err > DIVERGED_M
    if far.any():
        events.append((float(t[np.argmax(far)]), f"diverged: position error over {DIVERGED_M:g} m"))
    z = xs[:, 2]
    with np.errstate(invalid="ignore"):
        flown = np.maximum.accumulate(np.nan_to_num(z, nan=0.0) < -_AIRBORNE_Z_M)
        hit = flown & (z >= -GROUND_Z_M) & (sp_z < -IMPACT_SETPOINT_M)
    if hit.any():
        k = int(np.argmax(hit))
        vz = float(np.nanmax(xs[max(0, k - 10):k + 1, 5]))
        events.append((float(t[k]), f"ground impact at {max(vz, 0.0):.1f} m/s down, the setpoint "
                                    f"{-float(sp_z[k]):.1f} m above the ground"))
    if law_fault is not None:
        events.append((float(law_fault.t_s), f"the law failed: {law_fault.reason}"))
    if not events:
        return None
    t_s, reason = min(events)
    return {"t_s": t_s, "reason": reason}


def judge(t: np.ndarray, xs: np.ndarray, pos_err: np.ndarray, att_err: np.ndarray, sp_position: np.ndarray,
          bounds, law_fault=None) -> dict:
    """The verdict of a flight (module docstring) from its control ticks: times ``t`` (s), the
    true states ``xs``, the errors and the setpoint positions, against ``bounds`` (an
    ``autopilot.references.Bounds``). Returns ``verdict``, ``stable``, ``bounds``, ``exceeded``
    (a list of dicts: bound, limit, value, by, from_s) and ``lost`` (None, or reason and t_s)."""
    t = np.asarray(t, dtype=float)
    lost = _lost(t, xs, pos_err, np.asarray(sp_position, dtype=float)[:, 2], law_fault)
    last = t >= (t[-1] if len(t) else 0.0) - 1.0 + 1e-9
    exceeded = []
    for name, err, sel in (("pos_err_max_m", pos_err, slice(None)), ("att_err_max_deg", att_err, slice(None)),
                           ("final_pos_err_m", pos_err, last)):
        limit = float(getattr(bounds, name))
        e = np.where(np.isnan(err[sel]), np.inf, err[sel])
        over = e >= limit
        if len(e) and over.any():
            value = float(e.max())
            exceeded.append({"bound": name, "limit": limit, "value": value, "by": value - limit,
                             "from_s": float(t[sel][np.argmax(over)])})
    if not len(t) and lost is None:
        lost = {"t_s": 0.0, "reason": "nothing was flown"}
    verdict = "lost" if lost is not None else "degraded" if exceeded else "stable"
    return {"verdict": verdict, "stable": verdict == "stable", "bounds": bounds.as_dict(), "exceeded": exceeded,
            "lost": lost}


_UNITS = {"pos_err_max_m": ("position error", "m", 3), "att_err_max_deg": ("attitude error", "deg", 1),
          "final_pos_err_m": ("final position error", "m", 3)}


def describe_verdict(v: dict) -> str:
    """One line: ``stable``, ``degraded: attitude error 79.9 deg > 15 deg (by 64.9) from t = 5.3 s``,
    ``lost at t = 5.87 s: ground impact at 7.1 m/s down, ...``."""
    if v["verdict"] == "lost":
        return f"lost at t = {v['lost']['t_s']:.2f} s: {v['lost']['reason']}"
    if v["verdict"] == "degraded":
        parts = []
        for e in v["exceeded"]:
            what, unit, nd = _UNITS[e["bound"]]
            parts.append(f"{what} {e['value']:.{nd}f} {unit} >= {e['limit']:g} {unit} (by {e['by']:.{nd}f}) "
                         f"from t = {e['from_s']:.2f} s")
        return "degraded: " + "; ".join(parts)
    b = v["bounds"]
    return (f"stable (within {b['pos_err_max_m']:g} m, {b['att_err_max_deg']:g} deg, final "
            f"{b['final_pos_err_m']:g} m)")


def flight_metrics(log, bounds, wall_time_s: float | None = None) -> dict:
    """The figures of a flight (module docstring) and its verdict against ``bounds``."""
    p = log.params
    idx = log.control_indices()
    xs = log.x[idx]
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
    out.update(judge(log.t_ctrl, xs, pos_err, att_err, log.setpoint_position, bounds, log.law_fault))
    if wall_time_s is not None:
        out["wall_time_s"] = float(wall_time_s)
    if log.law_fault is not None:
        out["law_fault"] = log.law_fault.as_dict()
    if log.faults:
        after = log.t_ctrl >= log.faults[0][0] - 1e-9
        out["fault_t_s"] = float(log.faults[0][0])
        out.update({k.replace("_err_", "_err_after_fault_", 1): v
                    for k, v in _summary(pos_err[after], att_err[after]).items()})
    return out
