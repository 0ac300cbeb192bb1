"""Flight logs and their replay into a Rerun recording (read back with rerun.chunk.RrdReader)."""

import numpy as np
import pytest

from gcs.cli import main as gcs_main
from sim.cli import main as sitl_main
from sim.inprocess.flightlog import FORMAT, FlightLogError, read_flight_log


@pytest.fixture(scope="module")
def demo_log_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "demo.npz"
    assert sitl_main(["demo", "--in-process", "--log", str(path)]) == 0
    return path


def test_flight_log_round_trip(demo_log_file):
    log = read_flight_log(demo_log_file)
    assert str(log["airframe"]) == "tiltarm" and list(log["rotor_names"]) == ["m1", "m2", "m3", "m4"]
    assert log["t"].shape == (4000,) and log["position"].shape == (4000, 3)
    np.testing.assert_allclose(np.diff(log["t"]), 0.01, atol=1e-12)
    hold = (log["t"] >= 20) & (log["t"] < 30)
    np.testing.assert_allclose(log["position"][hold, 2], -2.5, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(log["quaternion"], axis=1), 1.0, atol=1e-12)


def _save(tmp_path, **arrays):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


def test_bad_flight_logs(tmp_path, demo_log_file):
    good = dict(np.load(demo_log_file))
    with pytest.raises(FlightLogError, match="no such file"):
        read_flight_log(tmp_path / "absent.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(FlightLogError, match="not a flight log"):
        read_flight_log(junk)
    with pytest.raises(FlightLogError, match=f"not a {FORMAT} file"):
        read_flight_log(_save(tmp_path, **{**good, "format": np.array("other/9")}))
    no_pos = {k: v for k, v in good.items() if k != "position"}
    with pytest.raises(FlightLogError, match="key 'position' missing"):
        read_flight_log(_save(tmp_path, **no_pos))
    nan = good["rotor_speed"].copy()
    nan[5, 1] = np.nan
    with pytest.raises(FlightLogError, match="key 'rotor_speed' holds NaN"):
        read_flight_log(_save(tmp_path, **{**good, "rotor_speed": nan}))
    with pytest.raises(FlightLogError, match=r"key 'tilt' has shape \(4000, 3\), expected \(4000, 4\)"):
        read_flight_log(_save(tmp_path, **{**good, "tilt": good["tilt"][:, :3]}))


def test_replay_writes_readable_recording(tmp_path, demo_log_file, capsys):
    from rerun.chunk import RrdReader

    out = tmp_path / "flight.rrd"
    assert gcs_main(["replay", str(demo_log_file), "-o", str(out)]) == 0
    assert "4000 samples of tiltarm" in capsys.readouterr().out
    rows: dict[str, int] = {}
    z = None
    t = None
    for chunk in RrdReader(out).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        if chunk.entity_path == "/telemetry/position/d":
            rb = chunk.to_record_batch()
            z = np.array([v[0] for v in rb.column("Scalars:scalars").to_pylist()])
            t = rb.column("sim_time").cast("int64").to_numpy() / 1e9
    assert rows["/world/vehicle"] == 4000
    for name in ("m1", "m2", "m3", "m4"):
        assert rows[f"/telemetry/rotor_speed/{name}"] == 4000
        assert rows[f"/telemetry/tilt_deg/{name}"] == 4000
    log = read_flight_log(demo_log_file)
    np.testing.assert_allclose(z, log["position"][:, 2], atol=1e-12)
    np.testing.assert_allclose(t, log["t"], atol=1e-9)


def test_replay_errors(tmp_path, capsys):
    assert gcs_main(["replay", str(tmp_path / "none.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        gcs_main(["--help"])
    assert info.value.code == 0
    with pytest.raises(SystemExit) as info:
        gcs_main(["replay", "--help"])
    assert info.value.code == 0
