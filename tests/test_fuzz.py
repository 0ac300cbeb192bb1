"""Property tests (Hypothesis) of every MAVLink parser and handler: random bytes, and
structurally valid frames of every message of the common dialect with random fields (NaN, +-inf,
extremes, random target ids) and a correct CRC, at the flight stack's HIL and GCS entries and at
the physics' HIL entry. Nothing may raise; whatever is accepted must leave the vehicle sane: every
parameter finite and in its range, the actuator commands finite and within their limits.

The processes' shells are real (their UDP sockets bound to 127.0.0.1, sending to the discard
port), fed datagrams directly: ``FlightStackProcess.handle`` and ``PhysicsServer.handle_datagram``.
``bench/fuzz.py`` sprays a million such frames at a flying SITL over UDP."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.app import FlightStackProcess
from autopilot.core import FlightCore
from autopilot.estimator import MAG_NED
from autopilot.mavlink import hil
from autopilot.mavlink.dialect import SIM_COMPONENT, mavlink as M, packer, parse_datagram, parser
from autopilot.mavlink.wire import Framer
from fuzz_frames import INT_RANGES, MESSAGES, SPECIAL_FLOATS, TARGETS, fields_of, pack
from params import load_airframe

HIL_PEER = ("127.0.0.1", 9)              # the discard port: what the shells send goes nowhere
GCS_PEER = ("127.0.0.1", 19)
FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                         HealthCheck.function_scoped_fixture])


def field(name: str, ctype: str, n: int):
    if name in ("target_system", "target_component"):
        return st.sampled_from(TARGETS) | st.integers(0, 255)
    if ctype == "char":
        return st.binary(max_size=n or 1)
    if ctype in ("float", "double"):
        one = st.sampled_from(SPECIAL_FLOATS) | st.floats(width=32 if ctype == "float" else 64)
    else:
        one = st.integers(*INT_RANGES[ctype])
    return st.lists(one, min_size=n, max_size=n) if n else one


def messages(names=None):
    """A message of ``names`` (default: every message of the dialect) with random fields."""
    pool = sorted(MESSAGES) if names is None else list(names)
    return st.sampled_from(pool).flatmap(
        lambda name: st.tuples(*[field(f, t, n) for f, t, n in fields_of(MESSAGES[name])]).map(
            lambda args, cls=MESSAGES[name]: cls(*args)))


def frames(names=None, src=(255, 190)):
    """The valid-CRC frame of such a message from system/component ``src`` (None if pymavlink
    refuses to pack the values)."""
    mav = packer(*src)
    return messages(names).map(lambda m: pack(m, mav))


@pytest.fixture(scope="module")
def flight_stack():
    core = FlightCore(load_airframe("tiltarm"), "geometric")
    fs = FlightStackProcess(core, f"udpout:{HIL_PEER[0]}:{HIL_PEER[1]}", [f"udpout:{GCS_PEER[0]}:{GCS_PEER[1]}"])
    _step(fs, 1.0)                                           # an estimate: arming and modes can be tried
    yield fs
    fs.close()


def _step(fs, seconds: float) -> None:
    """Sensor samples of a vehicle at rest through the real HIL path (encode, datagram, handle)."""
    framer = Framer(1, SIM_COMPONENT)
    g = fs.core.g
    t_us = max(fs.core.t_us, 0) + 4000
    for _ in range(int(round(seconds * 250))):
        parts = [hil.encode_position(framer, t_us, np.zeros(3), np.zeros(3))] if t_us % 20_000 == 0 else []
        parts.append(hil.encode_sensor(framer, t_us, np.array([0.0, 0.0, -g]), np.zeros(3), np.array(MAG_NED),
                                       0.0))
        fs.handle(b"".join(parts), HIL_PEER)
        t_us += 4000


def _sane(fs) -> None:
    ps = fs.core.params
    for spec in ps.specs:
        v = ps.values[spec.name]
        assert math.isfinite(v) and spec.min <= v <= spec.max, (spec.name, v)
    assert fs.last_answer == b"" or _answer_ok(fs)


def _answer_ok(fs) -> bool:
    known, other, bad = hil.HilParser().parse(fs.last_answer)
    assert bad == 0 and not other and [k[0].name for k in known] == ["HIL_ACTUATOR_CONTROLS"]
    thr, tilt, _ = fs.amap.decode(known[0][3])               # HilError if NaN or out of range
    assert np.all((0.0 <= thr) & (thr <= 100.0)) and np.all(np.isfinite(tilt))
    return True


@FUZZ
@given(data=st.binary(max_size=800))
def test_random_bytes_at_every_flight_stack_entry_change_nothing(flight_stack, data):
    fs = flight_stack
    before = dict(fs.core.params.values), fs.core.commander.mode, fs.core.t_us
    for peer in (HIL_PEER, GCS_PEER, ("127.0.0.1", 4)):
        fs.handle(data, peer)
    if not parse_datagram(parser(), data)[0]:                # no valid frame in it: nothing moved
        assert (dict(fs.core.params.values), fs.core.commander.mode, fs.core.t_us) == before
    _sane(fs)


@settings(FUZZ, max_examples=250)
@given(frame=frames())
def test_every_message_of_the_dialect_at_the_gcs_link(flight_stack, frame):
    fs = flight_stack
    if frame is None:
        return
    fs.handle(frame, GCS_PEER)
    _step(fs, 0.02)
    _sane(fs)


GCS_HANDLED = ("COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST",
               "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_REQUEST_INT", "MISSION_REQUEST_LIST", "MISSION_ACK",
               "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET",
               "SETUP_SIGNING", "FILE_TRANSFER_PROTOCOL", "PING", "HEARTBEAT")


@FUZZ
@given(frame=frames(GCS_HANDLED))
def test_the_commands_param_mission_and_offboard_handlers(flight_stack, frame):
    fs = flight_stack
    if frame is None:
        return
    fs.handle(frame, GCS_PEER)
    _step(fs, 0.02)
    _sane(fs)


@FUZZ
@given(cmd=st.sampled_from([M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
                            M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_MISSION_START, M.MAV_CMD_REQUEST_MESSAGE,
                            M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_PREFLIGHT_STORAGE,
                            M.MAV_CMD_NAV_RETURN_TO_LAUNCH]),
       params=st.lists(st.sampled_from(SPECIAL_FLOATS) | st.floats(width=32) | st.integers(-10, 10).map(float),
                       min_size=7, max_size=7))
def test_every_command_with_random_params_is_answered_and_safe(flight_stack, cmd, params):
    fs = flight_stack
    sent = []
    fs.gcs._send = lambda data, addr: sent.append(data)
    try:
        mav = packer(255, 190)
        fs.handle(mav.command_long_encode(1, 1, cmd, 0, *params).pack(mav), GCS_PEER)
    finally:
        fs.gcs._send = fs._send_gcs if fs.tlogs else fs.sock.sendto
    acks = [m for d in sent for m in parse_datagram(parser(), d)[0] if m.get_type() == "COMMAND_ACK"]
    assert [a.command for a in acks] == [cmd]                # every command is answered, once
    _step(fs, 0.02)
    _sane(fs)


PHYSICS_MESSAGES = sorted(hil.PHYSICS_MESSAGES)


@FUZZ
@given(frame=frames(PHYSICS_MESSAGES, src=(1, SIM_COMPONENT)))
def test_the_hil_messages_from_the_physics_with_random_fields(flight_stack, frame):
    fs = flight_stack
    if frame is None:
        return
    fs.finished = False
    fs.handle(frame, HIL_PEER)
    fs.finished = False                                      # a random HEARTBEAT may say POWEROFF
    _step(fs, 0.02)
    _sane(fs)
    s = fs.core.state
    assert s is None or (np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.velocity)))


@pytest.fixture(scope="module")
def physics():
    from sim.app import PhysicsServer
    from sim.config import LinkConfig
    from sim.world import WorldConfig
    from sitl_helpers import free_port

    port = free_port()
    srv = PhysicsServer(WorldConfig("tiltarm"), LinkConfig(f"udpin:127.0.0.1:{port}"))
    srv.peer = ("127.0.0.1", 9)
    yield srv
    srv.close()


@FUZZ
@given(frame=frames(sorted(hil.FLIGHT_STACK_MESSAGES) + ["HIL_SENSOR", "COMMAND_LONG"], src=(1, 1)),
       t_us=st.integers(0, 2**64 - 1) | st.just(0))
def test_the_hil_messages_from_the_flight_stack_at_the_physics(physics, frame, t_us):
    srv = physics
    if frame is None:
        return
    srv.handle_datagram(frame, srv.peer, t_us)
    srv.handle_datagram(frame, ("127.0.0.1", 4), t_us)      # a stranger: dropped
    assert np.all(np.isfinite(srv.commands)) and np.all([0.0 <= c <= 100.0 for c in srv.commands[:4]])
    assert np.all(np.isfinite(srv.wind.mean)) and np.all(np.abs(srv.wind.mean) <= 50.0)


@FUZZ
@given(data=st.binary(max_size=800))
def test_random_bytes_at_the_physics(physics, data):
    srv = physics
    before = list(srv.commands), srv.wind.mean.copy()
    assert srv.handle_datagram(data, srv.peer, 0) in (True, False)
    if not parse_datagram(parser(), data)[0]:
        assert list(srv.commands) == before[0] and np.array_equal(srv.wind.mean, before[1])


def test_a_peers_liveness_probe_is_no_drop_on_either_side(flight_stack, physics):
    """``PeerProbe``'s empty datagram (sent from its own socket when a reply is overdue, so
    from an address that is no link) is neither a message nor a drop; one byte from there is
    one drop (a resend under load added the probe to the junk test's count: 10,001 of 10,000)."""
    fs, srv = flight_stack, physics
    stranger = ("127.0.0.1", 4)
    before = fs.dropped, srv.dropped
    for _ in range(3):
        fs.handle(b"", stranger)
        assert srv.handle_datagram(b"", stranger, 0) is False
    assert (fs.dropped, srv.dropped) == before
    fs.handle(b"\x00", stranger)
    srv.handle_datagram(b"\x00", stranger, 0)
    assert (fs.dropped, srv.dropped) == (before[0] + 1, before[1] + 1)


def test_every_message_class_of_the_dialect_five_times_each_at_both_flight_stack_entries(flight_stack):
    """A sweep that misses none of the dialect's messages (Hypothesis samples them): five random
    instances of each, from a seeded generator, at the GCS and the HIL entry."""
    from fuzz_frames import random_message

    fs = flight_stack
    rng = np.random.default_rng(15)
    gcs, sim = packer(255, 190), packer(1, SIM_COMPONENT)
    sent = 0
    for name in sorted(MESSAGES):
        for _ in range(5):
            msg = random_message(rng, MESSAGES[name])
            for mav, peer in ((gcs, GCS_PEER), (sim, HIL_PEER)):
                frame = pack(msg, mav)
                if frame is not None:
                    fs.handle(frame, peer)
                    fs.finished = False
                    sent += 1
        _step(fs, 0.004)
        _sane(fs)
    assert sent >= 2 * 5 * len(MESSAGES) * 0.95 and len(MESSAGES) > 200
