"""The PX4 conformance suite: what MAVSDK's plugins (and MAVProxy) ask of a PX4 multicopter,
against a ``tiltsitl run``: the version, MAVLink FTP (a directory listed), the component metadata (every
served parameter with its unit and range), the log files (listed, downloaded byte for byte
through a lossy link), the health and arming checks (events) through an injected GPS failure
(failure), and a flight of a QGC plan, position control and a geofence."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sitl_helpers import children_of_this_process, free_port, start_sitl, stop_sitl

pytestmark = [pytest.mark.e2e]

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples" / "mavsdk"


@pytest.mark.waits
@pytest.mark.seconds(60)
def test_mavsdk_lists_ftp_gets_the_parameter_metadata_and_downloads_the_last_ulog_through_lossy10(tmp_path):
    """... and reads the health and arming checks (``events``) through a GPS failure (``failure``)."""
    from pyulog import ULog

    logs = tmp_path / "logs"
    first = subprocess.run([sys.executable, "-m", "sim.cli", "run", "--scenario", "hover", "--duration", "1",
                            "--log-dir", str(logs), "--hil-port", str(free_port())],
                           capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stdout + first.stderr
    (last_run,) = logs.glob("*/*/flight.ulg")
    api, gcs = free_port(), free_port()
    sitl = start_sitl("--log-dir", logs, "--hil-port", free_port(), "--gcs", f"udpout:127.0.0.1:{gcs}",
                      "--api", f"udpout:127.0.0.1:{api}", "--api-fault", "lossy10",
                      "--speed", "0.5")                                  # a short log of this run when listed
    dl = tmp_path / "downloaded"
    (dl / "ftp").mkdir(parents=True)
    env = dict(os.environ, HOME=str(tmp_path))                           # MAVSDK's metadata cache: this test's
    scripts = {"logs": ("logfile_download.py", api, str(dl)),           # first: this run's log still short
               "info": ("firmware_version.py", gcs, ""),
               "ftp": ("ftp_list_dir.py", gcs, "/logs/" + last_run.parent.parent.name),
               "download": ("ftp_download_file.py", gcs, f"/logs/{last_run.parent.parent.name}/"
                                                        f"{last_run.parent.name}/flight.ulg"),
               "metadata": ("component_metadata.py", gcs, str(tmp_path / "parameters.json")),
               "health": ("health_and_arming_checks.py", gcs, "")}
    runs = {}
    try:
        for name, (script, port, arg) in scripts.items():
            runs[name] = subprocess.run([sys.executable, str(EXAMPLES / script), f"udpin://127.0.0.1:{port}", arg]
                                        + ([str(dl / "ftp")] if name == "download" else []),
                                        capture_output=True, text=True, timeout=240, env=env)
    finally:
        out = stop_sitl(sitl)
    for name, r in runs.items():
        print(name, r.returncode, r.stdout[-1500:], r.stderr[-1500:])
    print(out[-1500:])
    assert all(r.returncode == 0 for r in runs.values())
    # info: AUTOPILOT_VERSION's flight software 1.0.0, FLIGHT_INFORMATION streamed at MAVSDK's 1 Hz
    assert "flight software 1.0.0" in runs["info"].stdout and "flight uid 0" in runs["info"].stdout
    # FTP: the run folders of the day, as the vehicle's tree has them
    listed = [line.split()[1] for line in runs["ftp"].stdout.splitlines() if line[:2] in ("D ", "F ")]
    assert sorted(listed) == sorted(p.name for p in last_run.parent.parent.iterdir())
    assert (dl / "ftp" / "flight.ulg").read_bytes() == last_run.read_bytes()     # ftp.download, burst reads
    # the parameter metadata: every parameter the vehicle serves, with its unit and range
    meta = {p["name"]: p for p in json.loads((tmp_path / "parameters.json").read_text())["parameters"]}
    from autopilot.control import load_law
    from autopilot.parameters import Parameters
    from params import load_airframe

    served = {s.name: s for s in Parameters(load_law("geometric").parameters, load_airframe("tiltarm")).specs}
    assert set(meta) == set(served) and len(meta) > 40
    for name, s in served.items():
        assert (meta[name]["units"], meta[name]["min"], meta[name]["max"]) == (s.unit, s.min, s.max), name
    assert "-- {} parameters".format(len(served)) in runs["metadata"].stdout
    # events: the health and arming checks (can arm, GPS fine), a GPS failure in them, then cleared
    sections = runs["health"].stdout.split("\n-- ")
    ready, off, back = (next(s for s in sections if s.startswith(k)) for k in ("ready:", "GPS off:", "GPS back:"))
    assert "can arm or run: True" in ready and "component gps: present, ok" in ready
    assert "component gps: present, error" in off and "component local_position_estimate: present, ok" in off
    assert "component gps: present, ok" in back and "problem" not in ready + back
    got = runs["logs"]
    files = sorted(dl.glob("log-*.ulg"))
    assert [f.name.split("-")[1] for f in files] == ["0", "1"]          # the last run, then this one
    assert files[0].read_bytes() == last_run.read_bytes()             # byte for byte
    (now,) = [p for p in logs.glob("*/*/flight.ulg") if p != last_run]
    listed = files[1].read_bytes()
    assert len(listed) > 1000 and now.read_bytes().startswith(listed)   # this run's: as long as when listed
    u = ULog(str(files[0]))
    assert not u.file_corruption and u.get_dataset("vehicle_local_position").data["timestamp"][-1] > 0.9e6
    assert "Requesting missing range" in got.stdout + got.stderr       # the link lost pieces: asked again
    assert "Traceback" not in out and children_of_this_process() == []


@pytest.mark.realtime
@pytest.mark.seconds(110)
def test_mavsdk_flies_a_qgc_plan_position_control_and_a_geofence(tmp_path):
    """MAVSDK's mission_raw imports a QGroundControl plan and flies it to total/total, ending in a
    return to the nearer rally point; action.goto_location flies to a point and holds; manual_control
    flies POSCTL from a stick stream; the geofence plugin uploads a fence and the vehicle holds where
    it breaches it; tiltgcs uploads and downloads the plan and flies a stick script."""
    from pyulog import ULog

    from autopilot.geodesy import geodetic_to_local
    from autopilot.mavlink.px4 import PX4_NAV_STATE

    from gcs.plans import read_plan, read_waypoints

    logs = tmp_path / "logs"
    api, gcs = free_port(), free_port()
    sitl = start_sitl("--log-dir", logs, "--hil-port", free_port(), "--gcs", f"udpout:127.0.0.1:{gcs}",
                      "--api", f"udpout:127.0.0.1:{api}",
                      "--speed", "2", "--param", "COM_RC_LOSS_T=2",        # a starved script's sticks: late, not lost
                      "--param", "COM_DISARM_PRFLT=60",    # tiltgcs arm, then takeoff: two process starts apart
                      # goto.py's 7 m from the rally point (home follows the landed vehicle) within its 12 s
                      "--param", "MPC_XY_CRUISE=2")
    runs = {}
    tiltgcs = [sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{gcs}", "--timeout", "20", "mission"]
    plan = EXAMPLES / "tiltsitl-mission.plan"
    try:
        for name in ("mission_import.py", "goto.py", "manual_control.py", "geofence.py"):
            runs[name] = subprocess.run([sys.executable, str(EXAMPLES / name), f"udpin://127.0.0.1:{api}"],
                                        capture_output=True, text=True, timeout=300)
            if runs[name].returncode:
                break
        # tiltgcs: the plan up (mission, fence, rally points), and down again as a plan and as waypoints
        for step in (["upload", str(plan)], ["download", str(tmp_path / "back.plan")],
                     ["download", str(tmp_path / "back.waypoints")]):
            runs["tiltgcs " + step[0] + " " + step[1].rsplit(".", 1)[-1]] = subprocess.run(
                tiltgcs + step, capture_output=True, text=True, timeout=120)
        # tiltgcs's stick script: 2 s of full forward stick in POSCTL, then centred
        script = tmp_path / "sticks.csv"
        script.write_text("t,x,y,z,r\n0,0,0,0.5,0\n0.5,1,0,0.5,0\n2.5,0,0,0.5,0\n5,0,0,0.5,0\n")
        for step in (["arm"], ["takeoff", "2.5"], ["sticks", str(script)], ["land"]):
            runs["tiltgcs " + step[0]] = subprocess.run(tiltgcs[:-1] + step, capture_output=True, text=True,
                                                        timeout=120)
    finally:
        out = stop_sitl(sitl)
    for name, r in runs.items():
        print(name, r.returncode, r.stdout[-1500:], r.stderr[-800:])
    print(out[-1500:])
    assert [r.returncode for r in runs.values()] == [0] * 11
    assert "sticks: 4 rows over 5.0 s of vehicle time in posctl" in runs["tiltgcs sticks"].stdout
    assert "uploaded 4 mission item(s), 0 fence item(s), 1 rally point(s)" in runs["tiltgcs upload plan"].stdout
    sent, back, wpl = read_plan(str(plan)), read_plan(str(tmp_path / "back.plan")), read_waypoints(
        str(tmp_path / "back.waypoints"))
    assert [(i.command, i.frame) for i in back.mission] == [(22, 1), (16, 1), (16, 1), (20, 1)]   # local NED, as kept
    assert [i.command for i in wpl.mission] == [22, 16, 16, 20] and wpl.home is not None
    assert [(r.command, round(r.x, 7), round(r.y, 7), r.z) for r in back.rally] == [
        (5100, sent.rally[0].x, sent.rally[0].y, sent.rally[0].z)]                       # as uploaded
    assert "Mission progress: 4/4" in runs["mission_import.py"].stdout
    (ulg,) = logs.glob("*/*/flight.ulg")
    u = ULog(str(ulg))
    texts = [(m.timestamp * 1e-6, m.message) for m in u.logged_messages]
    said = [t for _, t in texts]
    lp = u.get_dataset("vehicle_local_position").data
    st = u.get_dataset("vehicle_status").data

    def where(t_s):
        k = int(np.searchsorted(lp["timestamp"], t_s * 1e6))
        return np.array([lp["x"][k], lp["y"][k], lp["z"][k]])

    # the vehicle's geodetic origin (from its first GNSS fix: the receiver's error is in it) and home
    origin = (float(lp["ref_lat"][-1]), float(lp["ref_lon"][-1]), float(lp["ref_alt"][-1]))
    home = u.get_dataset("home_position").data
    (t_fence,) = [t for t, s in texts if s == "fence of 4 items uploaded"]
    k = max(i for i, t in enumerate(home["timestamp"]) if t <= t_fence * 1e6 and np.isfinite(home["lat"][i]))
    home_ll = (int(round(home["lat"][k] * 1e7)), int(round(home["lon"][k] * 1e7)))   # the geofence script's home
    # the plan: its return went to the rally point (2.0 m N, 3.5 m E), nearer than home, and landed there
    rally = geodetic_to_local(473977600, 85456400, 488000, origin)
    (t_rally,) = [t for t, s in texts if s == "rally point reached: landing"]
    t_down = min(t for t, s in texts if s == "landed: disarmed" and t > t_rally)
    np.testing.assert_allclose(where(t_down)[:2], rally[:2], atol=0.3)
    # goto_location (DO_REPOSITION): 5 m north, 5 m east and 4 m above the home of that flight, held there
    ((t_go, text),) = [(t, s) for t, s in texts if s.startswith("repositioning to")]
    n, e, up = (float(w) for w in text.replace(",", "").split()[2::3])
    np.testing.assert_allclose(where(t_go + 12.0), (n, e, -up), atol=0.1)
    assert "At " in runs["goto.py"].stdout and "4.00 m above home" in runs["goto.py"].stdout
    # position control: flown in POSCTL (nav_state 2), forward and right, then down to a landing
    posctl = st["timestamp"][st["nav_state"] == PX4_NAV_STATE["POSCTL"]] * 1e-6
    assert len(posctl) and "position control" in said
    during = (lp["timestamp"] >= posctl[0] * 1e6) & (lp["timestamp"] <= posctl[-1] * 1e6)
    assert lp["x"][during].max() - lp["x"][during].min() > 3.0 and lp["y"][during].max() > 2.0
    # tiltgcs's sticks: the second stretch of POSCTL flew 4 m north (0.25 s ramps at 2 m/s^2, 2 m/s), then held
    (t_sticks,) = [t for t, s in texts if s == "position control"][1:]
    moved = where(t_sticks + 5.0) - where(t_sticks)
    assert abs(moved[0] - 4.0) < 0.3 and abs(moved[1]) < 0.1 and abs(moved[2]) < 0.1, moved
    # the geofence: the breach said once, the vehicle held at the fence, 0.0001 deg (11.1 m) north of home
    (t_breach,) = [t for t, s in texts if s.startswith("geofence breached")]
    assert said.count("fence of 4 items uploaded") == 1
    assert [s for s in said if s.startswith("geofence")] == [
        "geofence breached: outside the fence's inclusion polygon of 4 vertices, holding"]
    edge = geodetic_to_local(home_ll[0] + 1000, home_ll[1], 488000, origin)[0]     # the fence's north side
    held = where(t_breach + 1.5)
    assert edge - 0.05 < held[0] < edge + 0.5, (held, edge)
    assert "Traceback" not in out and children_of_this_process() == []
