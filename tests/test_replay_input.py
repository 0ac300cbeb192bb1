"""``tiltgcs replay`` of a file it cannot replay: one line, exit 2, naming the two kinds it reads
(``gcs.replay.log_kind``: by the file's first bytes, not its name), nothing written. Before: an
airframe ``.toml`` or random bytes gave numpy's text about pickled object arrays, a ``.npy`` or an
empty file an internal error (exit 70)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from autopilot.mavlink.dialect import mavlink, packer
from gcs.cli import main as gcs

AIRFRAME = Path(__file__).resolve().parents[1] / "params" / "airframes" / "tiltarm.toml"
KINDS = ("tiltgcs replay reads a ULog (.ulg: a `tiltsitl run` folder's flight.ulg, a PX4 flight's), a flight "
         "log (.npz, from `tiltsitl demo --log`) or a MAVLink telemetry log (.tlog: a `tiltsitl run` folder's, "
         "QGroundControl's, MAVProxy's)")


def _random_bytes(tmp_path):
    path = tmp_path / "noise.bin"
    path.write_bytes(np.random.default_rng(28).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    return path


def _npy(tmp_path):
    path = tmp_path / "array.npy"
    np.save(path, np.arange(5.0))
    return path


def _empty(tmp_path):
    path = tmp_path / "empty.tlog"
    path.write_bytes(b"")
    return path


@pytest.mark.parametrize("make, why", [
    (lambda tmp: AIRFRAME, " (an airframe file? give it as --airframe, beside a .tlog)"),
    (_random_bytes, ""),
    (_npy, " (one NumPy array, not a flight log's .npz)"),
    (_empty, " (empty)"),
], ids=["airframe toml", "random bytes", "npy", "empty tlog"])
def test_a_file_replay_cannot_read_is_one_line_naming_what_it_reads(make, why, tmp_path, capsys):
    path = make(tmp_path)
    out = tmp_path / "out.rrd"
    assert gcs(["replay", str(path), "-o", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == f"tiltgcs: error: {path}: cannot replay it{why}: {KINDS}\n"
    assert not out.exists()


def test_a_zip_that_is_no_flight_log_says_what_replay_reads(tmp_path, capsys):
    path = tmp_path / "truth.npz"
    np.savez(path, t=np.arange(3.0))                 # a log of another kind (no format tag)
    assert gcs(["replay", str(path), "-o", str(tmp_path / "out.rrd")]) == 2
    assert capsys.readouterr().err == (f"tiltgcs: error: {path}: not a tiltsitl-flight-log/1 file (no format tag); "
                                       f"{KINDS}\n")


def test_a_telemetry_log_is_known_by_its_bytes_whatever_its_name(tmp_path, capsys):
    """A killed run's ``.tlog.part`` file (``autopilot.mavlink.tlog``: per frame an 8-byte
    big-endian time stamp, then the frame) replays as a .tlog."""
    mav = packer(1, 1)
    part = tmp_path / "gcs.tlog.part"
    part.write_bytes(b"".join(struct.pack(">Q", k * 1_000_000) + mav.heartbeat_encode(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
        mavlink.MAV_STATE_STANDBY).pack(mav) for k in range(3)))
    out = tmp_path / "out.rrd"
    assert gcs(["replay", str(part), "-o", str(out)]) == 0
    assert "3 messages of system 1" in capsys.readouterr().out
    assert out.read_bytes()[:4] == b"RRF2"
