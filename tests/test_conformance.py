"""The PX4 conformance suite: what MAVSDK's plugins (and MAVProxy) ask of a PX4 multicopter,
against a ``tiltsitl run``: the log files (list, download byte for byte through a lossy link)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sitl_helpers import children_of_this_process, free_port, start_sitl, stop_sitl

pytestmark = [pytest.mark.e2e]

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples" / "mavsdk"


@pytest.mark.waits
@pytest.mark.seconds(38)
def test_mavsdk_downloads_the_last_runs_ulog_byte_for_byte_through_lossy10(tmp_path):
    from pyulog import ULog

    logs = tmp_path / "logs"
    first = subprocess.run([sys.executable, "-m", "sim.cli", "run", "--scenario", "hover", "--duration", "1",
                            "--log-dir", str(logs), "--hil-port", str(free_port())],
                           capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stdout + first.stderr
    (last_run,) = logs.glob("*/*/flight.ulg")
    api = free_port()
    sitl = start_sitl("--log-dir", logs, "--hil-port", free_port(), "--no-gcs", "--api", f"udpout:127.0.0.1:{api}",
                      "--api-fault", "lossy10", "--speed", "0.5")          # a short log of this run when listed
    dl = tmp_path / "downloaded"
    dl.mkdir()
    try:
        got = subprocess.run([sys.executable, str(EXAMPLES / "logfile_download.py"), f"udpin://127.0.0.1:{api}",
                              str(dl)], capture_output=True, text=True, timeout=240)
    finally:
        out = stop_sitl(sitl)
    print(got.stdout[-2000:], got.stderr[-2000:], out[-1500:])
    assert got.returncode == 0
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
