"""HIL messages encoded and decoded in memory (pymavlink, no sockets)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink import hil
from autopilot.geodesy import ORIGIN, geodetic_to_local, local_to_geodetic
from autopilot.mavlink.hil import ActuatorMap, HilError, isa
from autopilot.mavlink.wire import Framer
from autopilot.rotation import euler_to_quat
from sim.dynamics import f
from sim.sensors import MAG_NED, NoiseSpec, Sensors
from sim.model import initial_state, pack_input


# the physics' calls of the encoders (sim/app.py), as the tests below use them
def sensor_message(mav, t_us, imu):
    return hil.encode_sensor(mav, t_us, imu.accel, imu.gyro, imu.mag, imu.baro_alt_m)


def truth_message(mav, t_us, x, force):
    return hil.encode_truth(mav, t_us, x[0:3], x[3:6], x[6:10], x[10:13], force)


position_message = hil.encode_position


def roundtrip(data: bytes, framer=None):
    """The frame through pymavlink's parser (the reference: it must accept the struct codec's
    bytes)."""
    rx = mavlink.MAVLink(None)
    out = rx.parse_buffer(data)
    assert len(out) == 1 and out[0].get_type() != "BAD_DATA"
    return out[0]


def payload(data: bytes):
    """The flat payload of one frame, through the HIL link's own parser."""
    known, other, bad = hil.HilParser().parse(data)
    assert bad == 0 and not other and len(known) == 1
    return known[0][3]


def _exact_imu(p, x, u):
    return Sensors(NoiseSpec.named("off"), np.random.default_rng(0), 9.81).imu(x, f(0.0, x, u, p))


def test_sensor_message_at_rest_and_in_flight(tiltarm_plant):
    p = tiltarm_plant
    mav = Framer(1, 1)
    x = initial_state(p)
    u = pack_input(p, np.zeros(4), np.zeros(4), armed=False)
    m = roundtrip(sensor_message(mav, 4000, _exact_imu(p, x, u)), mav)
    assert m.time_usec == 4000 and m.fields_updated == (1 << 13) - 1
    np.testing.assert_allclose([m.xacc, m.yacc, m.zacc], [0, 0, -9.81], atol=1e-5)   # held by the ground
    assert m.abs_pressure == pytest.approx(isa(ORIGIN[2])[0]) and m.pressure_alt == pytest.approx(ORIGIN[2])
    np.testing.assert_allclose([m.xmag, m.ymag, m.zmag], MAG_NED, atol=1e-7)
    # rolled 30 deg in free fall: specific force zero, field rotated into the body
    x = initial_state(p, position=(0, 0, -100.0), quaternion=euler_to_quat(math.radians(30), 0, 0),
                      angular_velocity=(0.1, -0.2, 0.3))
    m = roundtrip(sensor_message(mav, 8000, _exact_imu(p, x, u)), mav)
    np.testing.assert_allclose([m.xacc, m.yacc, m.zacc], 0.0, atol=1e-5)
    np.testing.assert_allclose([m.xgyro, m.ygyro, m.zgyro], [0.1, -0.2, 0.3], atol=1e-7)
    c, s_ = math.cos(math.radians(30)), math.sin(math.radians(30))
    np.testing.assert_allclose([m.xmag, m.ymag, m.zmag],
                               [MAG_NED[0], c * MAG_NED[1] + s_ * MAG_NED[2], -s_ * MAG_NED[1] + c * MAG_NED[2]],
                               atol=1e-7)
    assert m.pressure_alt == pytest.approx(ORIGIN[2] + 100.0)
    assert isa(100.0)[0] == pytest.approx(1001.29, abs=0.01)       # ISA: -12 hPa per 100 m


def test_truth_and_position_messages(tiltarm_plant):
    p = tiltarm_plant
    mav = Framer(1, 1)
    x = initial_state(p, position=(1.5, -2.0, -3.25), velocity=(0.1, 0.2, -0.3),
                      quaternion=euler_to_quat(0.1, 0.2, 0.3), angular_velocity=(0.01, 0.02, 0.03))
    u = pack_input(p, np.zeros(4), np.zeros(4), armed=False)
    xdot = f(0.0, x, u, p)
    imu, force = Sensors(NoiseSpec.named("off"), np.random.default_rng(0), 9.81).measure(x, xdot)
    np.testing.assert_allclose(force, imu.accel, atol=1e-12)        # no noise: the same specific force
    m = roundtrip(truth_message(mav, 12000, x, force), mav)
    assert m.get_type() == "HIL_STATE_QUATERNION" and m.time_usec == 12000
    np.testing.assert_allclose(geodetic_to_local(m.lat, m.lon, m.alt), x[0:3], atol=0.012)  # 1e-7 deg ~ 1.1 cm
    np.testing.assert_allclose(m.attitude_quaternion, x[6:10], rtol=1e-6)
    np.testing.assert_allclose(np.array([m.vx, m.vy, m.vz]) / 100.0, x[3:6], atol=0.005)
    # unarmed in the air: free fall, the body feels no specific force
    np.testing.assert_allclose([m.xacc, m.yacc, m.zacc], 0.0, atol=1.0)
    # the geodetic conversion itself is exact to the int rounding
    for ned in [(0.0, 0.0, 0.0), (123.4, -56.7, -8.9), (-300.0, 250.0, -40.0)]:
        lat, lon, alt = local_to_geodetic(*ned)
        np.testing.assert_allclose(geodetic_to_local(lat, lon, alt), ned, atol=0.006)
    odo = roundtrip(position_message(mav, 12000, x[0:3], x[3:6]), mav)
    assert odo.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_MOCAP and math.isnan(odo.q[0])
    np.testing.assert_allclose([odo.x, odo.y, odo.z, odo.vx, odo.vy, odo.vz], x[0:6], rtol=1e-6)


def test_sensor_noise_is_seeded_and_has_the_documented_sizes(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p, position=(0, 0, -5.0))
    xdot = np.zeros(p.n_state)
    a = Sensors(NoiseSpec(), np.random.default_rng(1), 9.81)
    b = Sensors(NoiseSpec(), np.random.default_rng(1), 9.81)
    ra = [a.imu(x, xdot) for _ in range(4000)]
    rb = [b.imu(x, xdot) for _ in range(4000)]
    np.testing.assert_array_equal([r.gyro for r in ra], [r.gyro for r in rb])      # same seed, same draws
    gyro = np.array([r.gyro for r in ra])
    np.testing.assert_allclose(gyro.mean(0), a.gyro_bias, atol=4 * 0.005 / math.sqrt(4000))
    np.testing.assert_allclose(gyro.std(0), 0.005, rtol=0.05)
    acc = np.array([r.accel for r in ra])
    np.testing.assert_allclose(acc.std(0), 0.05, rtol=0.05)
    pos = np.array([a.position(x)[0] for _ in range(4000)])
    np.testing.assert_allclose(pos.std(0), [0.0011, 0.0009, 0.0013], rtol=0.05)    # Table 4.1
    with pytest.raises(TypeError, match="Generator"):
        Sensors(NoiseSpec(), 1, 9.81)
    with pytest.raises(ValueError, match="unknown noise model"):
        NoiseSpec.named("loud")


def test_actuator_mapping_round_trip(tiltarm):
    amap = ActuatorMap.of(tiltarm)
    mav = Framer(1, 1)
    thr = np.array([10.0, 55.5, 99.0, 0.0])
    tilt = np.radians([-80.0, -10.0, 0.0, 45.0])
    m = roundtrip(amap.encode(mav, 4000, thr, tilt, True), mav)
    assert m.time_usec == 4000 and m.flags == 1 and m.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert m.controls[4] == pytest.approx(-1.0) and m.controls[6] == pytest.approx(0.0)
    t2, a2, armed = amap.decode(payload(amap.encode(mav, 4000, thr, tilt, True)))
    np.testing.assert_allclose(t2, thr, atol=1e-4)
    np.testing.assert_allclose(a2, tilt, atol=1e-6)
    assert armed
    assert amap.decode(payload(amap.encode(mav, 0, thr, tilt, False)))[2] is False


@pytest.mark.parametrize("bad", [float("nan"), 1.5, -0.5])
def test_bad_actuator_values_are_rejected(tiltarm, bad):
    amap = ActuatorMap.of(tiltarm)
    mav = mavlink.MAVLink(None)
    controls = [0.5] * 16
    controls[2] = bad
    msg = mav.hil_actuator_controls_encode(0, controls, 128, 1)
    with pytest.raises(HilError):
        amap.decode(payload(msg.pack(mav)))


@pytest.mark.parametrize("url,msg", [("udp:127.0.0.1:4560", "expected udpin"), ("udpin:127.0.0.1:x", "number"),
                                     ("udpin:127.0.0.1:70000", "out of range"), ("udpin:4560", "expected")])
def test_bad_endpoints(url, msg):
    from autopilot.mavlink.endpoints import parse_endpoint
    with pytest.raises(ValueError, match=msg):
        parse_endpoint(url, ("udpin",))
    assert parse_endpoint("udpin:127.0.0.1:4560", ("udpin",)) == ("udpin", "127.0.0.1", 4560)
