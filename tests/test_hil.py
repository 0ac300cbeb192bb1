"""HIL messages encoded and decoded in memory (pymavlink, no sockets)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.rotation import euler_to_quat
from sim.dynamics import f
from autopilot.hil_link import ActuatorMap, HilError
from sim.hil import isa, sensor_message, truth_message
from sim.model import initial_state, pack_input


def roundtrip(msg, mav):
    rx = mavlink.MAVLink(None)
    out = rx.parse_buffer(msg.pack(mav))
    assert len(out) == 1
    return out[0]


def test_sensor_message_at_rest_and_in_flight(tiltarm_plant):
    p = tiltarm_plant
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    x = initial_state(p)
    u = pack_input(p, np.zeros(4), np.zeros(4), armed=False)
    m = roundtrip(sensor_message(mav, 4000, x, f(0.0, x, u, p), 9.81), mav)
    assert m.time_usec == 4000 and m.fields_updated == (1 << 13) - 1
    np.testing.assert_allclose([m.xacc, m.yacc, m.zacc], [0, 0, -9.81], atol=1e-5)   # held by the ground
    assert m.abs_pressure == pytest.approx(1013.25) and m.pressure_alt == 0.0
    # rolled 30 deg in free fall: specific force zero, field rotated into the body
    x = initial_state(p, position=(0, 0, -100.0), quaternion=euler_to_quat(math.radians(30), 0, 0),
                      angular_velocity=(0.1, -0.2, 0.3))
    m = roundtrip(sensor_message(mav, 8000, x, f(0.0, x, u, p), 9.81), mav)
    np.testing.assert_allclose([m.xacc, m.yacc, m.zacc], 0.0, atol=1e-5)
    np.testing.assert_allclose([m.xgyro, m.ygyro, m.zgyro], [0.1, -0.2, 0.3], atol=1e-7)
    assert m.pressure_alt == pytest.approx(100.0)
    assert isa(100.0)[0] == pytest.approx(1001.29, abs=0.01)       # ISA: -12 hPa per 100 m


def test_truth_message(tiltarm_plant):
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    x = initial_state(tiltarm_plant, position=(1.5, -2.0, -3.25), velocity=(0.1, 0.2, -0.3),
                      quaternion=euler_to_quat(0.1, 0.2, 0.3), angular_velocity=(0.01, 0.02, 0.03))
    m = roundtrip(truth_message(mav, 12000, x), mav)
    np.testing.assert_allclose([m.x, m.y, m.z], x[0:3], rtol=1e-6)
    np.testing.assert_allclose(m.q, x[6:10], rtol=1e-6)
    np.testing.assert_allclose([m.vx, m.vy, m.vz], x[3:6], rtol=1e-6)
    assert m.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_NAIVE


def test_actuator_mapping_round_trip(tiltarm):
    amap = ActuatorMap.of(tiltarm)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    thr = np.array([10.0, 55.5, 99.0, 0.0])
    tilt = np.radians([-80.0, -10.0, 0.0, 45.0])
    m = roundtrip(amap.encode(mav, 4000, thr, tilt, True), mav)
    assert m.time_usec == 4000 and m.flags == 1 and m.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert m.controls[4] == pytest.approx(-1.0) and m.controls[6] == pytest.approx(0.0)
    t2, a2, armed = amap.decode(m)
    np.testing.assert_allclose(t2, thr, atol=1e-4)
    np.testing.assert_allclose(a2, tilt, atol=1e-6)
    assert armed
    assert amap.decode(roundtrip(amap.encode(mav, 0, thr, tilt, False), mav))[2] is False


@pytest.mark.parametrize("bad", [float("nan"), 1.5, -0.5])
def test_bad_actuator_values_are_rejected(tiltarm, bad):
    amap = ActuatorMap.of(tiltarm)
    mav = mavlink.MAVLink(None)
    controls = [0.5] * 16
    controls[2] = bad
    msg = mav.hil_actuator_controls_encode(0, controls, 128, 1)
    with pytest.raises(HilError):
        amap.decode(msg)


@pytest.mark.parametrize("url,msg", [("udp:127.0.0.1:4560", "expected udpin"), ("udpin:127.0.0.1:x", "number"),
                                     ("udpin:127.0.0.1:70000", "out of range"), ("udpin:4560", "expected")])
def test_bad_endpoints(url, msg):
    from autopilot.hil_link import parse_endpoint
    with pytest.raises(ValueError, match=msg):
        parse_endpoint(url, ("udpin",))
    assert parse_endpoint("udpin:127.0.0.1:4560", ("udpin",)) == ("udpin", "127.0.0.1", 4560)
