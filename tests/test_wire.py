"""The struct codec of the HIL link (``autopilot.mavlink.wire``) against pymavlink,
its reference: byte-identical frames for random values of every message of the dialect, the same
values back from pymavlink's frames, and nothing accepted that pymavlink rejects (random bytes,
bit flips, truncations, splices of valid frames)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.mavlink import hil
from autopilot.mavlink.dialect import SIM_COMPONENT, mavlink as M, packer
from autopilot.mavlink.wire import MAGIC_V2, FrameParser, Framer, Layout
from fuzz_frames import MESSAGES, pack, random_message

PROPS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
HIL_NAMES = [lay.name for lay in hil.HIL_LAYOUTS]
LAYOUTS = {name: Layout(name) for name in MESSAGES}


def wire_values(msg) -> tuple:
    """A pymavlink message's payload as the flat wire-order tuple of :class:`Layout`."""
    cls = type(msg)
    out = []
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    for name, n in zip(cls.ordered_fieldnames, cls.array_lengths):
        v = getattr(msg, f"_{name}_raw" if types[name] == "char" else name)     # char: the bytes packed
        if n and types[name] != "char":
            out.extend(v)
        else:
            out.append(v)
    return tuple(out)


def reference(data: bytes) -> list:
    """Every message pymavlink's robust parser accepts in ``data``, as (msgid, system, component,
    payload), going on past a frame it raises on (as a stream receiver does)."""
    rx = packer(0, 0)
    rx.robust_parsing = True
    out = []
    first = True
    while True:
        try:
            m = rx.parse_char(data if first else b"")
        except Exception:                       # noqa: BLE001 - the reference's own rejection
            first = False
            continue
        first = False
        if m is None:
            return out
        if m.get_type() not in ("BAD_DATA", "UNKNOWN"):
            out.append((m.get_msgId(), m.get_srcSystem(), m.get_srcComponent(), wire_values(m)))


def same(a: tuple, b: tuple) -> bool:
    """Payload equality with NaN equal to NaN (the bit patterns come from one struct format)."""
    return len(a) == len(b) and all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
                                    for x, y in zip(a, b))


@st.composite
def message(draw, names=None):
    seed = draw(st.integers(0, 2**32 - 1))
    name = draw(st.sampled_from(sorted(MESSAGES) if names is None else names))
    return random_message(np.random.default_rng(seed), MESSAGES[name])


@PROPS
@given(msg=message(), system=st.integers(0, 255), component=st.integers(0, 255), seq=st.integers(0, 255))
def test_frames_are_byte_identical_to_pymavlink_for_every_message(msg, system, component, seq):
    mav = packer(system, component)
    mav.seq = seq
    want = pack(msg, mav)
    if want is None:
        return                                  # pymavlink refuses these values (a char field)
    f = Framer(system, component, seq)
    assert f.frame(LAYOUTS[msg.msgname], wire_values(msg)) == want
    assert f.seq == (seq + 1) % 256             # each frame advances the sequence, wrapping


@PROPS
@given(msg=message(HIL_NAMES), seq=st.integers(0, 255))
def test_the_hil_messages_parse_to_pymavlinks_values(msg, seq):
    mav = packer(1, SIM_COMPONENT)
    mav.seq = seq
    data = pack(msg, mav)
    if data is None:
        return                                  # pymavlink refuses these values (out of range)
    known, other, bad = hil.HilParser().parse(data)
    assert bad == 0 and not other and len(known) == 1
    lay, system, component, values = known[0]
    assert lay.name == msg.msgname and (system, component) == (1, SIM_COMPONENT)
    ref = reference(data)
    assert len(ref) == 1 and same(values, ref[0][3])


def test_hil_encoders_match_pymavlinks_encoders():
    """The four encoders of ``autopilot.mavlink.hil`` against pymavlink's own ``*_encode`` with
    the same arguments (the field order written out in the encoders is checked here)."""
    rng = np.random.default_rng(16)
    amap = hil.ActuatorMap(4, np.radians([-90.0] * 4), np.radians([90.0] * 4))
    for k in range(50):
        mav = packer(1, 1)
        mav.seq = k % 256
        f = Framer(1, 1, k)
        t = int(rng.integers(0, 2**40))
        a, g, m = rng.normal(0, 5, 3), rng.normal(0, 1, 3), rng.normal(0, 0.5, 3)
        alt = float(rng.uniform(-10, 100))
        p, temp = hil.isa(hil.ORIGIN[2] + alt)
        want = mav.hil_sensor_encode(t, *a, *g, *m, p, 0.0, hil.ORIGIN[2] + alt, temp, hil.FIELDS_ALL, 0).pack(mav)
        assert hil.encode_sensor(f, t, a, g, m, alt) == want
        mav.seq = f.seq
        nan4, nan21 = [math.nan] * 4, [math.nan] + [0.0] * 20
        want = mav.odometry_encode(t, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED, *a, nan4, *g, math.nan, math.nan,
                                   math.nan, nan21, nan21, 0, M.MAV_ESTIMATOR_TYPE_MOCAP, 100).pack(mav)
        assert hil.encode_position(f, t, a, g) == want
        thr, tilt = rng.uniform(0, 100, 4), rng.uniform(-1.5, 1.5, 4)
        mav.seq = f.seq
        controls = [float(v) / 100.0 for v in thr] + amap.normalized_tilt(tilt) + [0.0] * 8
        want = mav.hil_actuator_controls_encode(t, controls, 128, 1).pack(mav)
        assert amap.encode(f, t, thr, tilt, True) == want
    # the truth message: decoded by pymavlink to the quantized values the encoder computed
    q = np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    data = hil.encode_truth(Framer(1, 1), 7, [1.0, -2.0, -3.0], [0.5, -0.25, 0.125], q, [0.1, 0.2, 0.3],
                            [0.0, 0.0, -9.80665])
    m = packer(0, 0).parse_buffer(data)[0]
    assert (m.vx, m.vy, m.vz, m.zacc, m.ind_airspeed) == (50, -25, 12, -1000, 57)
    np.testing.assert_allclose(m.attitude_quaternion, q, rtol=1e-7)


def _datagram(rng: np.random.Generator, n: int) -> bytes:
    """``n`` valid frames: mostly HIL messages, some others (HEARTBEAT, PARAM_SET, ...)."""
    mav = packer(1, SIM_COMPONENT)
    parts = []
    while len(parts) < n:
        name = HIL_NAMES[int(rng.integers(0, 4))] if rng.random() < 0.8 else sorted(MESSAGES)[int(rng.integers(0, 200))]
        frame = pack(random_message(rng, MESSAGES[name]), mav)
        if frame is not None:
            parts.append(frame)
    return b"".join(parts)


def _corrupt(rng: np.random.Generator, data: bytes) -> bytes:
    b = bytearray(data)
    kind = int(rng.integers(0, 5))
    if kind == 0:                                            # bit flips
        for i in rng.choice(8 * len(b), size=int(rng.integers(1, 6)), replace=False):
            b[int(i) // 8] ^= 1 << (int(i) % 8)
    elif kind == 1:                                          # cut short
        b = b[:int(rng.integers(0, len(b)))]
    elif kind == 2:                                          # bytes inserted
        i = int(rng.integers(0, len(b) + 1))
        b[i:i] = rng.bytes(int(rng.integers(1, 12)))
    elif kind == 3:                                          # a length byte or flags byte changed
        starts = [i for i, v in enumerate(b) if v == MAGIC_V2]
        i = starts[int(rng.integers(0, len(starts)))] + int(rng.integers(1, 3))
        if i < len(b):
            b[i] = int(rng.integers(0, 256))
    else:                                                    # random bytes before and after
        b = bytearray(rng.bytes(int(rng.integers(0, 8)))) + b + bytearray(rng.bytes(int(rng.integers(0, 8))))
    return bytes(b)


@PROPS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 4))
def test_nothing_is_accepted_that_pymavlink_rejects(seed, n):
    """Corrupted datagrams: what the struct codec accepts is a subsequence of what pymavlink
    accepts, value for value; intact datagrams: the same frames."""
    rng = np.random.default_rng(seed)
    data = _datagram(rng, n)
    parser = FrameParser(hil.HIL_LAYOUTS)
    for blob, intact in ((data, True), (_corrupt(rng, data), False)):
        known, other, bad = parser.parse(blob)
        ref = [r for r in reference(blob) if r[0] in parser.layouts]
        mine = [(lay.msgid, s, c, v) for lay, s, c, v in known]
        if intact:
            assert bad == 0 and len(mine) == len(ref) and all(a[:3] == b[:3] and same(a[3], b[3])
                                                              for a, b in zip(mine, ref))
        it = iter(ref)
        assert all(any(a[:3] == b[:3] and same(a[3], b[3]) for b in it) for a in mine), "accepted a rejected frame"


@PROPS
@given(data=st.binary(max_size=600))
def test_random_bytes_are_rejected_as_pymavlink_rejects_them(data):
    known, other, bad = FrameParser(hil.HIL_LAYOUTS).parse(data)
    ref = [r for r in reference(data) if r[0] in {lay.msgid for lay in hil.HIL_LAYOUTS}]
    assert len(known) <= len(ref)
    if data and not known and not other:
        assert bad >= 1


def test_what_the_parser_refuses_and_counts():
    f = Framer(1, 1)
    good = hil.encode_sensor(f, 4000, [0.0, 0.0, -9.8], [0.0] * 3, [0.2, 0.0, 0.4], 1.0)
    parser = FrameParser(hil.HIL_LAYOUTS)
    assert [len(x) for x in parser.parse(good)[:2]] + [parser.parse(good)[2]] == [1, 0, 0]
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    flags = good[:2] + b"\x04" + good[3:]                    # an unknown incompatibility flag
    v1 = packer(1, 1)
    cases = {"bad CRC": bad_crc, "unknown flag": flags, "cut short": good[:-3], "junk": b"\x00\x01\x02",
             "junk then good": b"\x00\x01" + good}
    got = {name: parser.parse(data) for name, data in cases.items()}
    for name in ("bad CRC", "unknown flag", "cut short", "junk"):
        assert got[name][0] == [] and got[name][2] == 1, name
    assert len(got["junk then good"][0]) == 1 and got["junk then good"][2] == 1
    # a frame whose payload MAVLink 2 truncated to one byte (all zeros) is padded back
    zero = hil.encode_sensor(Framer(0, 0), 0, [0.0] * 3, [0.0] * 3, [0.0] * 3, -hil.ORIGIN[2])
    assert zero[1] < hil.SENSOR.size and parser.parse(zero)[0][0][3][0] == 0
    # MAVLink 1 is not spoken on the link: skipped whole, counted once
    hb = v1.heartbeat_encode(0, 0, 0, 0, 0)
    raw = bytearray(hb.pack(v1, force_mavlink1=True))
    assert raw[0] == 0xFE
    known, other, bad = parser.parse(bytes(raw) + good)
    assert len(known) == 1 and bad == 1 and not other
    # other messages come out whole for pymavlink
    param = v1.param_set_encode(1, 200, b"SIM_WIND_N", 3.0, 9).pack(v1)
    known, other, bad = parser.parse(param + good)
    assert other == [param] and len(known) == 1 and bad == 0
    assert struct.unpack("<H", good[-2:])[0] == packer(1, 1).parse_buffer(good)[0].get_crc()


def test_framer_refuses_ids_out_of_range():
    with pytest.raises(ValueError, match="0-255"):
        Framer(256, 1)
