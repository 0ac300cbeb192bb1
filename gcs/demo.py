"""The quick-start mission flown through the MAVLink link (``tiltgcs demo``, ``tiltsitl demo``):
take off to 2.5 m, the thesis' `eight` with its roll sinusoid streamed in offboard, a hover at
roll 15 deg and pitch 25 deg, land. Returns the figures and the verdict against
:data:`DEMO_BOUNDS`; the CLI only prints them."""

from __future__ import annotations

import math

import numpy as np

from autopilot.rotation import euler_to_rot, rot_to_euler, rotation_angle

#: the demo's bounds: the controllers issue's `eight` bounds x 1.5 (estimator, streamed), and the
#: attitude hover's
DEMO_BOUNDS = {"eight_pos_m": 0.12, "eight_att_deg": 9.0, "hover_pos_m": 0.05, "hover_att_deg": 1.0}
HOVER_ROLL_RAD, HOVER_PITCH_RAD, HOVER_S = math.radians(15.0), math.radians(25.0), 5.0


def _fly_eight(v) -> dict:
    from gcs.client import reference_plan

    plan, duration, _ = reference_plan("eight")
    start = plan(0.0)
    offset = v.position - np.asarray(start.position)
    roll, pitch, yaw = rot_to_euler(np.asarray(start.rotation))
    v.goto(*(np.asarray(start.position) + offset), yaw=yaw, roll=roll, pitch=pitch, hold=False)
    rep = v.stream(plan, duration, offset=offset)
    return {"pos_err_max_m": rep.pos_err_max, "pos_err_rms_m": rep.pos_err_rms,
            "att_err_max_deg": math.degrees(rep.att_err_max), "seconds": rep.duration}


def _hover_tilted(v, timeout: float) -> dict:
    p = v.position
    v.goto(p[0], p[1], -2.5, yaw=0.0, roll=HOVER_ROLL_RAD, pitch=HOVER_PITCH_RAD)
    hold = []
    t0 = v.sim_time
    target = np.array([p[0], p[1], -2.5])
    r_t = euler_to_rot(HOVER_ROLL_RAD, HOVER_PITCH_RAD, 0.0)
    while v.sim_time - t0 < HOVER_S:                  # simulation time, from the telemetry
        v.recv(["ATTITUDE_QUATERNION"], timeout)
        hold.append((np.linalg.norm(v.position - target), rotation_angle(v.rotation, r_t)))
    hold = np.array(hold)
    return {"pos_err_max_m": float(hold[:, 0].max()), "att_err_max_deg": math.degrees(float(hold[:, 1].max())),
            "seconds": HOVER_S}


def fly_demo(v, timeout: float) -> dict:
    """Fly the mission with the connected ``gcs.client.Vehicle``; the figures and ``ok``."""
    v.wait_ready()                                    # the pre-arm checks pass: arming is not refused
    v.arm()
    v.takeoff(2.5)
    out = {"eight": _fly_eight(v), "hover_attitude": _hover_tilted(v, timeout)}
    v.land()
    out["landed"] = [float(x) for x in v.position]
    return verdict(out)


def verdict(out: dict) -> dict:
    """``out`` with the bounds and ``ok`` (every figure within its bound)."""
    e, h = out["eight"], out["hover_attitude"]
    ok = (e["pos_err_max_m"] <= DEMO_BOUNDS["eight_pos_m"] and e["att_err_max_deg"] <= DEMO_BOUNDS["eight_att_deg"]
          and h["pos_err_max_m"] <= DEMO_BOUNDS["hover_pos_m"] and h["att_err_max_deg"] <= DEMO_BOUNDS["hover_att_deg"])
    return {**out, "bounds": DEMO_BOUNDS, "ok": bool(ok)}
