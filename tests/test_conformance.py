"""The PX4 conformance suite: what MAVSDK's plugins (and MAVProxy) ask of a PX4 multicopter,
against a ``tiltsitl run``: MAVLink FTP (a directory listed), the component metadata (every
served parameter with its unit and range), the log files (listed, downloaded byte for byte
through a lossy link)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_helpers import children_of_this_process, free_port, start_sitl, stop_sitl

pytestmark = [pytest.mark.e2e]

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples" / "mavsdk"


@pytest.mark.waits
@pytest.mark.seconds(38)
def test_mavsdk_lists_ftp_gets_the_parameter_metadata_and_downloads_the_last_ulog_through_lossy10(tmp_path):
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
    dl.mkdir()
    env = dict(os.environ, HOME=str(tmp_path))                           # MAVSDK's metadata cache: this test's
    scripts = {"ftp": ("ftp_list_dir.py", gcs, "/logs/" + last_run.parent.parent.name),
               "metadata": ("component_metadata.py", gcs, str(tmp_path / "parameters.json")),
               "logs": ("logfile_download.py", api, str(dl))}
    runs = {}
    try:
        for name, (script, port, arg) in scripts.items():
            runs[name] = subprocess.run([sys.executable, str(EXAMPLES / script), f"udpin://127.0.0.1:{port}", arg],
                                        capture_output=True, text=True, timeout=240, env=env)
    finally:
        out = stop_sitl(sitl)
    for name, r in runs.items():
        print(name, r.returncode, r.stdout[-1500:], r.stderr[-1500:])
    print(out[-1500:])
    assert all(r.returncode == 0 for r in runs.values())
    # FTP: the run folders of the day, as the vehicle's tree has them
    listed = [line.split()[1] for line in runs["ftp"].stdout.splitlines() if line[:2] in ("D ", "F ")]
    assert sorted(listed) == sorted(p.name for p in last_run.parent.parent.iterdir())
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
