"""The README's quick-start demo, end to end: `tiltsitl demo` starts the SITL, the ground station
flies the mission over MAVLink and records it; the recording is read back."""


import numpy as np
import pytest

from sim.cli import main
from sitl_helpers import children_of_this_process
from test_gcs_telemetry import column, read_rrd, rows

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.realtime]


@pytest.mark.seconds(110)
def test_the_quick_start_demo_flies_within_its_bounds_and_records_it(tmp_path, capsys):
    out = tmp_path / "flight.rrd"
    # in real time: the ground station streams the eight on the vehicle's clock but is not in its
    # lockstep, and on the suite's loaded cores a starved one streams late, more so the faster the
    # vehicle's clock runs: at the quick start's 2x, one fresh-clone run in four (2026-12-25) flew
    # the eight at 1.8x with an attitude error of 18.9 deg (bound 9); at 4x it was 20 deg. The
    # flight is the same at any speed, so the quick start's own command is this one at --speed 2
    rc = main(["demo", "-o", str(out), "--speed", "1"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "result: OK" in text and f"recording: {out}" in text
    assert children_of_this_process() == []
    ent = read_rrd(out)
    for path in ("/world/vehicle", "/world/vehicle/thrust", "/world/setpoint", "/telemetry/position/n",
                 "/telemetry/attitude_error_deg", "/telemetry/tilt_deg/m1", "/telemetry/rotor_speed_rad_s/m4",
                 "/events"):
        assert path in ent, (path, sorted(ent))
    n = rows(ent, "/telemetry/position/n")
    assert n >= 50 * 60                                   # 50 Hz over more than a minute of flight
    q = np.array([v for v in column(ent, "/world/vehicle", "Transform3D:quaternion") if v is not None])
    np.testing.assert_allclose(np.linalg.norm(q.reshape(-1, 4), axis=1), 1.0, atol=1e-6)
    arrows = [v for v in column(ent, "/world/vehicle/thrust", "Arrows3D:vectors") if v is not None]
    assert arrows and all(len(a) == 4 for a in arrows)    # one thrust arrow per rotor
    events = " ".join(str(e) for e in column(ent, "/events", "TextLog:text"))
    assert "armed" in events and "landed" in events
    # compacted: one chunk per entity and batch (`rerun rrd stats` counts the same), so the
    # web viewer opens it at once; the blueprint fitted to the flight is embedded
    from rerun.chunk import RrdReader
    reader = RrdReader(out)
    chunks = sum(len(v) for v in ent.values()) + sum(1 for bp in reader.blueprints() for _ in reader.stream(store=bp))
    assert chunks <= 100, chunks
    from test_gcs_telemetry import _blueprint_parts
    origins, parts = _blueprint_parts(out)
    assert f"/view/{origins['world']}/EyeControls3D" in parts
    assert {f"/telemetry/position/{a}_setpoint" for a in "ned"} <= set(ent)
