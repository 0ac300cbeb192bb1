"""The demos' figures and verdicts (``tiltsitl demo``): data in, a dict with ``ok`` out.

- In-process (``tiltsitl demo --in-process``): the hover-hold PD on the physics, take-off to
  2.5 m (0-8 s), hold, land (30-38 s); it passes within :data:`IN_PROCESS_BOUNDS`.
- SITL (``tiltsitl demo``): the two processes flown by the ground station (``tiltgcs demo``,
  which judges its own segments against its bounds and reports them); the figures here add the
  ground truth against the flight stack's setpoints over the time in the air, and the run passes
  if the launcher exited 0 and the ground station's verdict is OK.
"""

from __future__ import annotations

import time

import numpy as np

from autopilot.allocation import Allocator
from params import load_airframe

#: the in-process demo passes with a tracking error below ``pos_err_max_m``, a final height
#: |z| below ``final_abs_z_m`` (on the ground) and no saturated allocation tick
IN_PROCESS_BOUNDS = {"pos_err_max_m": 0.05, "final_abs_z_m": 1e-9, "saturated_ticks": 0}
IN_PROCESS_DURATION_S = 40.0
IN_PROCESS_HOLD_S = (20.0, 30.0)          #: the hold window of ``hold_pos_err_max_m``
#: flight-stack modes that count as "in the air" for the SITL demo's figures
FLYING_MODES = ("takeoff", "hold", "offboard", "land")


def in_process_demo(airframe: str = "tiltarm"):
    """Fly the in-process demo; returns (figures dict with ``ok``, flight log)."""
    from autopilot.control.hover_hold import HoverHold
    from autopilot.trajectory import TakeoffHoldLand
    from sim.inprocess.harness import fly
    from sim.model import initial_state, pack_params

    af = load_airframe(airframe)
    al = Allocator(af)
    controller = HoverHold(af, al.rank)
    truth = pack_params(af)
    ref = TakeoffHoldLand()
    wall0 = time.perf_counter()
    log = fly(truth, controller, al, ref, IN_PROCESS_DURATION_S, initial_state(truth))
    wall = time.perf_counter() - wall0
    idx = log.control_indices()
    err = np.linalg.norm(log.position[idx] - log.setpoint_position, axis=1)
    hold = (log.t_ctrl >= IN_PROCESS_HOLD_S[0]) & (log.t_ctrl < IN_PROCESS_HOLD_S[1])
    speeds = log.x[idx][:, truth.rotor_offset:truth.rotor_offset + truth.n_rotors][log.armed & (log.t_ctrl > 1.0)]
    final = log.position[-1]
    result = {
        "airframe": af.name, "controller": "hover-hold", "sim_time_s": float(log.t[-1]),
        "wall_time_s": wall, "realtime_factor": float(log.t[-1] / wall),
        "pos_err_max_m": float(err.max()), "hold_pos_err_max_m": float(err[hold].max()),
        "rotor_speed_min_rad_s": float(speeds.min()), "rotor_speed_max_rad_s": float(speeds.max()),
        "saturated_ticks": int(log.saturated.sum()), "final_position_m": final.tolist(),
        "final_z_m": float(final[2]),
    }
    result["ok"] = in_process_demo_ok(result)
    return result, log


def in_process_demo_ok(result: dict) -> bool:
    """The in-process demo's verdict on its figures (:data:`IN_PROCESS_BOUNDS`)."""
    b = IN_PROCESS_BOUNDS
    return bool(result["pos_err_max_m"] < b["pos_err_max_m"] and abs(result["final_z_m"]) < b["final_abs_z_m"]
                and result["saturated_ticks"] == b["saturated_ticks"])


def sitl_demo_result(rc: int, gcs_result: dict, sim_log, autopilot_log, wall_s: float) -> dict:
    """The SITL demo's figures: the ground station's report (``tiltgcs demo --json``), the
    tracking and estimator errors of the two logs over the ticks in the air, the run's speed,
    and ``ok`` (launcher exit 0 and the ground station's verdict)."""
    from sim.inprocess.metrics import sitl_metrics

    flying = np.isin(autopilot_log["mode"], list(FLYING_MODES))
    t_fly = autopilot_log["t"][flying]
    m = sitl_metrics(sim_log, {k: autopilot_log[k][flying] for k in ("t", "position", "velocity", "quaternion",
                                                                      "setpoint_position", "setpoint_rotation")})
    sim_s = float(sim_log["t"][-1])
    return {"eight": gcs_result["eight"], "hover_attitude": gcs_result["hover_attitude"],
            "bounds": gcs_result["bounds"], "landed": gcs_result["landed"],
            "in_air_s": float(t_fly[-1] - t_fly[0]), "tracking": m, "sim_time_s": sim_s, "wall_time_s": wall_s,
            "realtime_factor": sim_s / wall_s, "ok": bool(rc == 0 and gcs_result["ok"])}
