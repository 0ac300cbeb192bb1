"""MAVLink 2 signing in memory: the verifier's rules against pymavlink's signing as the
client, the GCS link refusing and counting, SETUP_SIGNING, the key files, and tlogs that never
hold a signature. The processes end to end: tests/test_link_hardening.py."""

import os
import stat

import pytest

from autopilot.mavlink.dialect import mavlink, packer, parse_datagram, parser
from autopilot.mavlink.signing import NEW_STREAM_WINDOW, Verifier, frame_signature, sign_with, timestamp_of
from params.signing import KeyFileError, read_key, write_key
from test_gcs_link import GCS, Bench, _texts

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
T0 = timestamp_of(1.8e9)                      # some time in 2027, 10 us units since 2015


def _client(key=KEY, ts=T0 + 1000, link_id=0):
    """A ground station's pymavlink packer that signs (system 255, component 190)."""
    mav = packer(255, 190)
    if key is not None:
        sign_with(mav, key, ts, link_id)
    return mav


def _frames(mav, msg) -> bytes:
    return msg.pack(mav)


def _parsed(data: bytes):
    msgs, bad = parse_datagram(parser(), data)
    assert bad == 0
    return msgs[0]


def _acks(msgs) -> list:
    return [m for m in msgs if m.get_type() == "COMMAND_ACK"]


def _check(v: Verifier, data: bytes):
    m = _parsed(data)
    return v.check(m.get_msgbuf(), m.get_msgId(), m.get_srcSystem(), m.get_srcComponent())


def _arm(mav):
    return mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def test_signed_frames_carry_the_trailer_and_pymavlink_verifies_ours():
    vehicle = packer(1, 1)
    sign_with(vehicle, KEY, T0)
    data = vehicle.heartbeat_encode(2, 12, 0, 0, 3).pack(vehicle)
    link_id, ts, sig = frame_signature(data)
    assert (link_id, ts, len(sig)) == (0, T0, 6)
    assert vehicle.signing.timestamp == T0 + 1                 # one tick per frame
    gcs = mavlink.MAVLink(None)                                 # pymavlink's own check, as tiltgcs uses it
    gcs.signing.secret_key = KEY
    assert [m.get_type() for m in gcs.parse_buffer(data)] == ["HEARTBEAT"]
    wrong = mavlink.MAVLink(None)
    wrong.signing.secret_key = OTHER
    wrong.robust_parsing = True
    assert [m.get_type() for m in wrong.parse_buffer(data)] == ["BAD_DATA"]


def test_verifier_accepts_signed_refuses_unsigned_other_key_and_replays():
    v = Verifier(KEY, _sender(T0))
    good = _client()
    first = _frames(good, _arm(good))
    assert _check(v, first) is None
    assert _check(v, _frames(good, _arm(good))) is None          # a newer timestamp: accepted
    assert _check(v, first) == "replay"                          # the same frame again
    assert _check(v, _frames(_client(None), _arm(_client(None)))) == "unsigned"
    bad = _client(OTHER)
    assert _check(v, _frames(bad, _arm(bad))) == "bad_signature"
    radio = _client(None)
    assert _check(v, _frames(radio, radio.radio_status_encode(200, 190, 0, 0, 0, 0, 0))) is None   # PX4: unsigned OK
    assert v.counts == {"accepted": 2, "unsigned_allowed": 1, "unsigned": 1, "bad_signature": 1, "replay": 1}
    assert v.refused == 3


def test_a_new_stream_more_than_a_minute_behind_is_a_replay_and_forgeries_move_nothing():
    v = Verifier(KEY, _sender(T0))
    old = _client(ts=T0 - NEW_STREAM_WINDOW - 10)
    assert _check(v, _frames(old, _arm(old))) == "replay"
    recent = _client(ts=T0 - NEW_STREAM_WINDOW + 10, link_id=1)
    assert _check(v, _frames(recent, _arm(recent))) is None
    # a forged frame with a far-future timestamp on the real client's stream does not lock it out
    # (pymavlink's own check records the timestamp before it checks the signature)
    forger = _client(OTHER, ts=T0 + 10**9)
    assert _check(v, _frames(forger, _arm(forger))) == "bad_signature"
    real = _client(ts=T0 + 5)
    assert _check(v, _frames(real, _arm(real))) is None
    assert v.packer.signing.timestamp >= T0 + 5                 # the sender follows what it accepted


def _sender(ts):
    mav = packer(1, 1)
    sign_with(mav, KEY, ts)
    return mav


def _signed_bench() -> tuple[Bench, list]:
    b = Bench()
    saved = []
    b.link.require_signing(KEY, T0, on_new_key=saved.append)
    b.rx.signing.secret_key = KEY             # the bench's GCS reads the vehicle's signed frames
    return b, saved


def _send(b: Bench, data: bytes) -> list:
    b.sent.clear()
    msgs, bad = parse_datagram(parser(), data)
    assert bad == 0
    b.link.handle(b.link.authenticate(msgs), GCS)
    return b.received()


def test_the_gcs_link_obeys_signed_commands_only_and_says_what_it_refused():
    b, _ = _signed_bench()
    b.fly(1.0)
    unsigned = _client(None)
    assert _acks(_send(b, _frames(unsigned, _arm(unsigned)))) == []   # no ACK: not even read
    bad = _client(OTHER)
    assert _acks(_send(b, _frames(bad, _arm(bad)))) == []
    assert not b.core.commander.armed
    good = _client()
    arm = _frames(good, _arm(good))
    (ack,) = [m for m in _send(b, arm) if m.get_type() == "COMMAND_ACK"]
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and b.core.commander.armed
    disarm = good.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    assert _acks(_send(b, _frames(good, disarm)))
    assert not b.core.commander.armed
    assert _acks(_send(b, arm)) == []                              # the arm replayed: refused
    assert not b.core.commander.armed
    c = b.link.signing.counts
    assert (c["accepted"], c["unsigned"], c["bad_signature"], c["replay"]) == (2, 1, 1, 1)


def test_refusals_are_said_at_most_every_five_simulated_seconds():
    b, _ = _signed_bench()
    unsigned = _client(None)
    got = []
    for k in range(40):                                            # 40 unsigned frames over 8 s
        got += _send(b, _frames(unsigned, unsigned.heartbeat_encode(6, 8, 0, 0, 0)))
        got += b.fly(0.2)
    said = [t for t in _texts(got) if t.startswith("signing refused")]
    assert said[0] == "signing refused 1 unsigned, 0 bad, 0 replay"
    # the 27th frame comes at 5.196 s of simulated time, the first one 5 s after the first report
    assert len(said) == 2 and said[1] == "signing refused 27 unsigned, 0 bad, 0 replay"
    assert b.link.signing.counts["unsigned"] == 40


def test_every_frame_the_vehicle_sends_is_signed():
    b, _ = _signed_bench()
    raw = []
    b.link._send = lambda data, addr: raw.append(data)
    b.fly(2.0)
    assert len(raw) > 100
    assert all(frame_signature(d) is not None for d in raw)
    assert len({frame_signature(d)[1] for d in raw}) == len(raw)     # one timestamp per frame


def test_setup_signing_from_a_signed_gcs_changes_the_key_and_keeps_it():
    b, saved = _signed_bench()
    b.fly(1.0)
    good = _client()
    setup = good.setup_signing_encode(1, 1, list(OTHER), T0 + 5000)
    b.rx = parser()
    b.rx.signing.secret_key = OTHER                                 # the answer is signed with the new key
    out = _send(b, _frames(good, setup))
    assert saved == [OTHER]
    assert "signing: new key set" in _texts(out)
    assert _acks(_send(b, _frames(good, _arm(good)))) == []         # the old key is refused now
    new = _client(OTHER, ts=T0 + 6000)
    (ack,) = [m for m in _send(b, _frames(new, _arm(new))) if m.get_type() == "COMMAND_ACK"]
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED


def test_setup_signing_without_signing_is_refused():
    b = Bench()
    good = _client(None)
    out = b.send(good.setup_signing_encode(1, 1, list(OTHER), T0))
    assert "SETUP_SIGNING refused: signing is off" in _texts(out)
    assert b.link.signing is None


def test_key_files_round_trip_owner_only_and_bad_ones_are_named(tmp_path):
    path = tmp_path / "k.key"
    write_key(str(path), KEY)
    assert read_key(str(path)) == KEY
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert path.read_text() == KEY.hex() + "\n"
    with pytest.raises(FileExistsError):
        write_key(str(path), OTHER)
    raw = tmp_path / "raw.bin"
    raw.write_bytes(OTHER)
    assert read_key(str(raw)) == OTHER
    bad = tmp_path / "bad.key"
    bad.write_text("not a key\n")
    with pytest.raises(KeyFileError, match=r"bad.key: expected 64 hexadecimal digits"):
        read_key(str(bad))
    with pytest.raises(KeyFileError, match="No such file"):
        read_key(str(tmp_path / "none.key"))


def test_a_tlog_of_a_signed_link_holds_no_signature(tmp_path):
    from autopilot.mavlink.tlog import TlogWriter

    vehicle = _sender(T0)
    data = vehicle.heartbeat_encode(2, 12, 0, 0, 3).pack(vehicle)
    path = tmp_path / "x.tlog"
    w = TlogWriter(str(path))
    w.write(1_000_000, data)
    w.close()
    raw = path.read_bytes()
    assert len(raw) == 8 + len(data) - 13
    assert KEY not in raw and frame_signature(raw[8:]) is None
    assert raw[8 + 2] & 0x01 == 0                                   # the signed flag cleared too
