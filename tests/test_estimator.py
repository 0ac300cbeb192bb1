"""The error-state EKF (autopilot.estimator) against analytic truth: accuracy, convergence,
input rejection, determinism, and the kernels against dense textbook formulas.

Truth is a closed-form trajectory: a figure-eight in position with sinusoidal roll, pitch and
yaw. Velocity, acceleration, Euler rates (hence body rates) are differentiated by hand, so the
specific force ``f = R^T (a - g e3)`` and the gyro are exact; the sensors add seeded white noise
(``numpy.random.default_rng``) and constant biases. IMU at 250 Hz, position source at 50 Hz
with the thesis Table 4.1 noise.
"""

import math

import numpy as np
import pytest

from autopilot import estimator as E
from autopilot.estimator import (MAG_NED, Estimator, EstimatorConfig, ImuSample,
                                 PositionSample)
from autopilot.rotation import euler_to_rot, hat, quat_to_rot, rot_to_euler, rotation_angle

G = 9.81
DT = 0.004                      # 250 Hz IMU
POS_EVERY = 5                   # 50 Hz position source
POS_STD = np.array([0.0011, 0.0009, 0.0013])
VEL_STD = np.array([0.001, 0.001, 0.01])
GYRO_BIAS = np.array([0.01, 0.01, 0.01])
ACCEL_BIAS = np.array([0.05, -0.05, 0.05])
MODES = ("3axis", "heading")


# -- truth --------------------------------------------------------------------------------

def figure_eight(t):
    """Position, velocity, acceleration (NED) and Euler angles and rates, closed form.

    Peak accelerations 0.5 / 1.0 / 0.15 m/s^2 (n, e, d); roll +-8.6 deg, pitch +-6.9 deg,
    yaw 0.3 +- 0.8 rad (so the horizontal accelerometer bias is observable)."""
    w = 0.5
    p = np.stack([2 * np.sin(w * t), np.sin(2 * w * t), -1.5 + 0.3 * np.sin(0.7 * t)], 1)
    v = np.stack([2 * w * np.cos(w * t), 2 * w * np.cos(2 * w * t), 0.21 * np.cos(0.7 * t)], 1)
    a = np.stack([-2 * w * w * np.sin(w * t), -4 * w * w * np.sin(2 * w * t),
                  -0.147 * np.sin(0.7 * t)], 1)
    eul = np.stack([0.15 * np.sin(1.1 * t + 0.3), 0.12 * np.sin(0.9 * t + 1.0),
                    0.3 + 0.8 * np.sin(0.25 * t)], 1)
    eul_d = np.stack([0.165 * np.cos(1.1 * t + 0.3), 0.108 * np.cos(0.9 * t + 1.0),
                      0.2 * np.cos(0.25 * t)], 1)
    return p, v, a, eul, eul_d


def hover(t):
    z = np.zeros_like(t)
    p = np.stack([z + 1.0, z - 2.0, z - 1.5], 1)
    eul = np.stack([z + 0.02, z - 0.03, z + 0.7], 1)
    return p, np.zeros_like(p), np.zeros_like(p), eul, np.zeros_like(eul)


def truth(kind, duration):
    """Sampled truth: t, p, v, a (NED), R (body -> NED), body rates, specific force."""
    t = np.arange(int(round(duration / DT)) + 1) * DT
    p, v, a, eul, eul_d = kind(t)
    ph, th = eul[:, 0], eul[:, 1]
    phd, thd, psd = eul_d.T
    # body rates of R = Rz(psi) Ry(theta) Rx(phi)
    om = np.stack([phd - psd * np.sin(th),
                   thd * np.cos(ph) + psd * np.sin(ph) * np.cos(th),
                   -thd * np.sin(ph) + psd * np.cos(ph) * np.cos(th)], 1)
    R = np.array([euler_to_rot(*e) for e in eul])
    f = np.einsum("nji,nj->ni", R, a - np.array([0.0, 0.0, G]))
    return t, p, v, a, R, om, f


def sensors(tr, rng, gyro_bias=GYRO_BIAS, accel_bias=ACCEL_BIAS):
    """IMU and position-source readings with seeded noise and constant biases."""
    t, p, v, a, R, om, f = tr
    n = len(t)
    acc = f + accel_bias + 0.05 * rng.standard_normal((n, 3))
    gyr = om + gyro_bias + 0.005 * rng.standard_normal((n, 3))
    mag = np.einsum("nji,j->ni", R, MAG_NED) + 0.003 * rng.standard_normal((n, 3))
    pn = p + POS_STD * rng.standard_normal((n, 3))
    vn = v + VEL_STD * rng.standard_normal((n, 3))
    return acc, gyr, mag, pn, vn


def run(tr, meas, config=None, record=None):
    """Feed every sample; returns the estimator and per-sample errors
    (position m, velocity m/s, attitude rad, acceleration m/s^2)."""
    config = EstimatorConfig() if config is None else config
    t, p, v, a, R, om, f = tr
    acc, gyr, mag, pn, vn = meas
    est = Estimator(config, gravity=G)
    err = np.zeros((len(t), 4))
    for k in range(len(t)):
        pos = PositionSample(t[k], pn[k], vn[k]) if k % POS_EVERY == 0 else None
        est.update(ImuSample(t[k], acc[k], gyr[k], mag[k]), pos)
        s = est.state()
        err[k] = (np.linalg.norm(s.position - p[k]), np.linalg.norm(s.velocity - v[k]),
                  rotation_angle(s.rotation, R[k]), np.linalg.norm(s.acceleration - a[k]))
        if record is not None:
            record.append((s, est.covariance_diagonal(), est.gyro_bias, est.accel_bias))
    return est, err


def rms(x):
    return float(np.sqrt(np.mean(x ** 2)))


def test_truth_generator_is_self_consistent():
    """The hand-derived body rates and specific force match finite differences of R and v."""
    t, p, v, a, R, om, f = truth(figure_eight, 4.0)
    k = np.arange(10, len(t) - 10, 97)
    rdot = (R[k + 1] - R[k - 1]) / (2 * DT)
    om_fd = np.array([[m[2, 1], m[0, 2], m[1, 0]] for m in np.einsum("nji,njk->nik", R[k], rdot)])
    assert np.max(np.abs(om_fd - om[k])) < 1e-5
    a_fd = (v[k + 1] - v[k - 1]) / (2 * DT)
    assert np.max(np.abs(a_fd - a[k])) < 1e-5
    v_fd = (p[k + 1] - p[k - 1]) / (2 * DT)
    assert np.max(np.abs(v_fd - v[k])) < 1e-4
    f_rest = np.einsum("nji,j->ni", R[k], np.array([0.0, 0.0, -G]))
    assert np.allclose(f[k], f_rest + np.einsum("nji,nj->ni", R[k], a[k]))


# -- accuracy and convergence --------------------------------------------------------------

@pytest.mark.parametrize("mode", MODES)
def test_figure_eight_accuracy_with_biases(mode):
    """30 s figure-eight, ~1 m/s^2, biases 0.01 rad/s and 0.05 m/s^2: errors after 5 s.

    Measured (seed 1): 3axis pos 0.43 mm, vel 1.96 mm/s, att 0.059 deg RMS (max 0.16);
    heading pos 0.43 mm, vel 2.0 mm/s, att 0.17 deg RMS; gyro bias within 3 %, accelerometer
    bias within 13 %. Over seeds 1-10: att RMS <= 0.13 (3axis) / 0.26 deg (heading)."""
    tr = truth(figure_eight, 30.0)
    est, err = run(tr, sensors(tr, np.random.default_rng(1)), EstimatorConfig(mag_fusion=mode))
    after = tr[0] >= 5.0
    assert rms(err[after, 0]) <= 0.02                   # position, m
    assert rms(err[after, 0]) <= 0.001                  # (measured 0.43 mm)
    assert rms(err[after, 1]) <= 0.005                  # velocity, m/s
    assert math.degrees(rms(err[after, 2])) <= 0.5      # attitude
    assert math.degrees(rms(err[after, 2])) <= (0.2 if mode == "3axis" else 0.35)
    # the acceleration output carries the accelerometer noise (0.05 * sqrt(3) = 0.087 m/s^2)
    assert rms(err[after, 3]) <= 0.12
    assert np.all(np.abs(est.gyro_bias - GYRO_BIAS) <= 0.3 * np.abs(GYRO_BIAS))
    assert np.all(np.abs(est.accel_bias - ACCEL_BIAS) <= 0.3 * np.abs(ACCEL_BIAS))


@pytest.mark.parametrize("mode", MODES)
def test_figure_eight_recovers_from_a_bad_initial_attitude(mode):
    """The first sample's accelerometer and magnetometer are those of an attitude off by
    roll 4, pitch -3, yaw 10 deg (11.3 deg in all): the error falls below 0.5 deg and stays.

    The heading mode needs the yaw to swing (period 25 s) to separate tilt from the horizontal
    accelerometer bias. Last above 0.5 deg, seeds 1-10: 3axis <= 2.0 s, heading <= 9.6 s."""
    tr = truth(figure_eight, 20.0)
    t, p, v, a, R, om, f = tr
    acc, gyr, mag, pn, vn = sensors(tr, np.random.default_rng(3))
    wrong = euler_to_rot(math.radians(4), math.radians(-3), math.radians(10)) @ R[0]
    acc[0] = wrong.T @ np.array([0.0, 0.0, -G])
    mag[0] = wrong.T @ MAG_NED
    _, err = run(tr, (acc, gyr, mag, pn, vn), EstimatorConfig(mag_fusion=mode))
    deg = np.degrees(err[:, 2])
    assert deg[0] > 10.0
    assert np.all(deg[t >= (3.0 if mode == "3axis" else 12.0)] < 0.5)
    assert np.all(deg[t >= 10.0] < (0.25 if mode == "3axis" else 0.5))


@pytest.mark.parametrize("mode", MODES)
def test_hover_converges_from_a_10_degree_yaw_error(mode):
    """At rest, the first magnetometer sample reads the field 10 deg off in yaw.

    The accelerometer bias here is vertical only: at rest a horizontal bias b is
    indistinguishable from a tilt of |b| / g (0.3 deg for 0.05 m/s^2; the figure-eight test
    covers it). Max error after 1 s, seeds 1-10: 0.36 deg (3axis), 0.36 deg (heading)."""
    tr = truth(hover, 10.0)
    t, p, v, a, R, om, f = tr
    acc, gyr, mag, pn, vn = sensors(tr, np.random.default_rng(3),
                                    gyro_bias=np.array([0.01, -0.01, 0.01]),
                                    accel_bias=np.array([0.0, 0.0, 0.05]))
    mag[0] = (euler_to_rot(0.0, 0.0, math.radians(10)) @ R[0]).T @ MAG_NED
    est, err = run(tr, (acc, gyr, mag, pn, vn), EstimatorConfig(mag_fusion=mode))
    deg = np.degrees(err[:, 2])
    assert deg[0] > 9.5
    assert np.all(deg[t >= 1.0] < 0.5)
    assert rms(err[t >= 1.0, 0]) < 0.001
    assert np.all(np.abs(est.gyro_bias - np.array([0.01, -0.01, 0.01])) <= 0.003)
    assert abs(est.accel_bias[2] - 0.05) <= 0.01     # the vertical bias is observable at rest


def test_triad_initialization_is_exact_on_noise_free_data():
    rng = np.random.default_rng(5)
    for _ in range(20):
        roll, pitch = rng.uniform(-1.0, 1.0, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        r = euler_to_rot(roll, pitch, yaw)
        est = Estimator(gravity=G)
        est.update(ImuSample(0.0, r.T @ np.array([0.0, 0.0, -G]), np.zeros(3), r.T @ MAG_NED),
                   PositionSample(0.0, [1.0, 2.0, -3.0], [0.1, 0.2, 0.3]))
        s = est.state()
        assert np.allclose(s.rotation, r, atol=1e-12)
        assert np.array_equal(s.position, [1.0, 2.0, -3.0])
        assert np.array_equal(s.velocity, [0.1, 0.2, 0.3])
        assert np.allclose(s.acceleration, 0.0, atol=1e-12)
        assert np.array_equal(est.gyro_bias, np.zeros(3))


def test_heading_mode_keeps_magnetic_disturbances_out_of_roll_and_pitch():
    """A field disturbed along body z (motor current) moves only the yaw in "heading" mode;
    the "3axis" update tilts the estimate (the trade-off documented in the module)."""
    r = euler_to_rot(0.1, -0.2, 0.5)
    bad_mag = r.T @ MAG_NED + np.array([0.0, 0.0, 0.05])
    moved = {}
    for mode in MODES:
        est = Estimator(EstimatorConfig(mag_fusion=mode), gravity=G)
        est.update(ImuSample(0.0, r.T @ np.array([0.0, 0.0, -G]), np.zeros(3), r.T @ MAG_NED),
                   PositionSample(0.0, np.zeros(3), np.zeros(3)))
        x, P = est._x.copy(), est._P.copy()
        E._mag_update(x, P, bad_mag, est._prm)
        moved[mode] = rot_to_euler(quat_to_rot(x[6:10])) - np.array([0.1, -0.2, 0.5])
    assert np.max(np.abs(moved["heading"][:2])) < 1e-12
    assert abs(moved["heading"][2]) > 1e-3
    assert np.max(np.abs(moved["3axis"][:2])) > 1e-3


# -- outputs, API and input handling --------------------------------------------------------

def test_state_outputs_are_the_documented_quantities():
    tr = truth(figure_eight, 3.0)
    acc, gyr, mag, pn, vn = sensors(tr, np.random.default_rng(2))
    est, _ = run(tr, (acc, gyr, mag, pn, vn))
    s = est.state()
    assert s.t == tr[0][-1]
    assert abs(np.linalg.norm(s.quaternion) - 1.0) < 1e-14
    assert np.allclose(s.angular_velocity, gyr[-1] - est.gyro_bias, rtol=0, atol=1e-15)
    a = s.rotation @ (acc[-1] - est.accel_bias) + np.array([0.0, 0.0, G])
    assert np.allclose(s.acceleration, a, rtol=0, atol=1e-12)
    assert s.angular_acceleration is None
    d = est.covariance_diagonal()
    assert d.shape == (15,) and np.all(d > 0)
    s.position[:] = 99.0                      # the caller's copy: the filter is unaffected
    assert not np.any(est.state().position == 99.0)


def test_gravity_is_the_constructor_argument():
    g = 9.80665
    r = euler_to_rot(0.0, 0.0, 0.3)
    imu = ImuSample(0.0, [0.0, 0.0, -g], np.zeros(3), r.T @ MAG_NED)
    est = Estimator(gravity=g)
    est.update(imu, PositionSample(0.0, np.zeros(3), np.zeros(3)))
    for k in range(1, 251):
        est.update(ImuSample(k * DT, [0.0, 0.0, -g], np.zeros(3), r.T @ MAG_NED),
                   PositionSample(k * DT, np.zeros(3), np.zeros(3)) if k % 5 == 0 else None)
    s = est.state()
    assert np.allclose(s.acceleration, 0.0, atol=1e-9)
    assert np.allclose(s.position, 0.0, atol=1e-9) and np.allclose(s.velocity, 0.0, atol=1e-9)
    assert rotation_angle(s.rotation, r) < 1e-9


def test_state_before_initialization_raises_and_imu_only_samples_wait():
    est = Estimator()
    assert not est.initialized
    with pytest.raises(RuntimeError, match="not initialized"):
        est.state()
    r = np.eye(3)
    for k in range(3):
        est.update(ImuSample(k * DT, [0.0, 0.0, -G], np.zeros(3), MAG_NED))
    assert not est.initialized
    with pytest.raises(RuntimeError):
        est.state()
    est.update(ImuSample(3 * DT, [0.0, 0.0, -G], np.zeros(3), r.T @ MAG_NED),
               PositionSample(3 * DT, np.zeros(3), np.zeros(3)))
    assert est.initialized and est.state().t == 3 * DT
    est.reset()
    assert not est.initialized
    with pytest.raises(RuntimeError):
        est.state()
    # after a reset the next sample is again the first: an earlier time is fine
    est.update(ImuSample(0.0, [0.0, 0.0, -G], np.zeros(3), MAG_NED),
               PositionSample(0.0, np.zeros(3), np.zeros(3)))
    assert est.initialized


def snapshot(est):
    return (est._x.copy(), est._P.copy(), est._last.copy(), est._out.copy(), est._t,
            est._initialized)


def same(a, b):
    return all(np.array_equal(u, v) for u, v in zip(a, b))


def test_dt_and_time_checks_raise_without_changing_anything():
    tr = truth(figure_eight, 1.0)
    acc, gyr, mag, pn, vn = sensors(tr, np.random.default_rng(4))
    est, _ = run(tr, (acc, gyr, mag, pn, vn))
    t = tr[0][-1]
    before = snapshot(est)
    for bad_t in (t, t - DT, t + 0.1001, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="dt"):
            est.update(ImuSample(bad_t, acc[-1], gyr[-1], mag[-1]))
        assert same(snapshot(est), before)
    with pytest.raises(ValueError, match="does not match"):
        est.update(ImuSample(t + DT, acc[-1], gyr[-1], mag[-1]),
                   PositionSample(t + DT + 0.002, pn[-1], vn[-1]))
    assert same(snapshot(est), before)
    est.update(ImuSample(t + 0.099, acc[-1], gyr[-1], mag[-1]))   # a long gap is accepted
    # before initialization too, time must advance
    fresh = Estimator()
    fresh.update(ImuSample(1.0, acc[0], gyr[0], mag[0]))
    with pytest.raises(ValueError, match="dt"):
        fresh.update(ImuSample(1.0, acc[0], gyr[0], mag[0]), PositionSample(1.0, pn[0], vn[0]))
    assert not fresh.initialized


def test_non_finite_input_is_rejected_and_the_run_continues_bitwise_unchanged():
    tr = truth(figure_eight, 2.0)
    t = tr[0]
    meas = sensors(tr, np.random.default_rng(6))
    acc, gyr, mag, pn, vn = meas
    clean, _ = run(tr, meas)

    est = Estimator(gravity=G)
    nan = np.array([0.0, float("nan"), 0.0])
    inf = np.array([float("inf"), 0.0, 0.0])
    kbad = 250                                  # a position-sample tick
    for k in range(len(t)):
        pos = PositionSample(t[k], pn[k], vn[k]) if k % POS_EVERY == 0 else None
        if k in (0, kbad):
            before = snapshot(est)
            bad = [(ImuSample(t[k], nan, gyr[k], mag[k]), pos),
                   (ImuSample(t[k], acc[k], inf, mag[k]), pos),
                   (ImuSample(t[k], acc[k], gyr[k], -inf), pos),
                   (ImuSample(t[k], acc[k], gyr[k], mag[k]), PositionSample(t[k], nan, vn[k])),
                   (ImuSample(t[k], acc[k], gyr[k], mag[k]), PositionSample(t[k], pn[k], inf))]
            for imu, p in bad:
                with pytest.raises(ValueError, match="non-finite"):
                    est.update(imu, p)
                assert same(snapshot(est), before)
        est.update(ImuSample(t[k], acc[k], gyr[k], mag[k]), pos)
    assert same(snapshot(est), snapshot(clean))


def test_deterministic_same_seed_bitwise_identical():
    tr = truth(figure_eight, 3.0)
    runs = []
    for seed in (11, 11, 12):
        rec = []
        run(tr, sensors(tr, np.random.default_rng(seed)), record=rec)
        runs.append(rec)
    for (s1, d1, g1, a1), (s2, d2, g2, a2) in zip(runs[0], runs[1]):
        for f in ("position", "velocity", "quaternion", "angular_velocity", "acceleration"):
            assert np.array_equal(getattr(s1, f), getattr(s2, f))
        assert np.array_equal(d1, d2) and np.array_equal(g1, g2) and np.array_equal(a1, a2)
    assert not np.array_equal(runs[0][-1][0].position, runs[2][-1][0].position)


def test_inputs_and_config_are_validated():
    with pytest.raises(ValueError, match="3-vector"):
        ImuSample(0.0, [0.0, 0.0], np.zeros(3), MAG_NED)
    with pytest.raises(ValueError, match="3-vector"):
        PositionSample(0.0, np.zeros((3, 1)), np.zeros(3))
    with pytest.raises(ValueError, match="gyro_std"):
        EstimatorConfig(gyro_std=-1.0)
    with pytest.raises(ValueError, match="velocity_std"):
        EstimatorConfig(velocity_std=(0.1, 0.0, 0.1))
    with pytest.raises(ValueError, match="mag_fusion"):
        EstimatorConfig(mag_fusion="6axis")
    with pytest.raises(ValueError, match="gravity"):
        Estimator(gravity=0.0)


def test_mag_ned_constant():
    i, d = math.radians(63), math.radians(2.5)
    assert np.allclose(MAG_NED, 0.47 * np.array([math.cos(i) * math.cos(d),
                                                  math.cos(i) * math.sin(d), math.sin(i)]))
    assert not MAG_NED.flags.writeable
    assert np.array_equal(np.array(EstimatorConfig().mag_ned), MAG_NED)
    assert EstimatorConfig().position_std == tuple(POS_STD)
    assert EstimatorConfig().velocity_std == tuple(VEL_STD)


# -- kernels against the dense textbook formulas (Sola 2017 §5-7) ---------------------------

def _rotvec_to_rot(v):
    ang = np.linalg.norm(v)
    k = hat(v / ang)
    return np.eye(3) + math.sin(ang) * k + (1 - math.cos(ang)) * k @ k


def _case(rng):
    a = rng.standard_normal((15, 15))
    P = a @ a.T * 1e-3 + np.eye(15) * 1e-4
    x = np.zeros(16)
    x[0:6] = rng.standard_normal(6)
    q = rng.standard_normal(4)
    x[6:10] = q / np.linalg.norm(q) * np.sign(q[0])
    x[10:16] = 0.01 * rng.standard_normal(6)
    return x, P


def _reset(P, dtheta):
    Gm = np.eye(15)
    Gm[6:9, 6:9] = np.eye(3) - hat(0.5 * dtheta)
    return Gm @ P @ Gm.T


def _joseph(P, H, Rm):
    S = H @ P @ H.T + Rm
    K = P @ H.T @ np.linalg.inv(S)
    IKH = np.eye(15) - K @ H
    return K, IKH @ P @ IKH.T + K @ Rm @ K.T


def _injected(x, dx):
    out = x.copy()
    out[0:6] += dx[0:6]
    out[10:16] += dx[9:15]
    r = quat_to_rot(x[6:10]) @ _rotvec_to_rot(dx[6:9])
    return out, r


def test_propagation_kernel_matches_dense_f_p_ft_plus_q():
    rng = np.random.default_rng(7)
    est = Estimator(gravity=G)
    prm = est._prm
    x, P0 = _case(rng)
    last = rng.standard_normal(6)
    f, w, dt = rng.standard_normal(3), rng.standard_normal(3), 0.004
    xk, P = x.copy(), P0.copy()
    E._propagate(xk, P, last.copy(), f, w, dt, prm)
    r0 = quat_to_rot(x[6:10])
    fa = 0.5 * (last[:3] + f) - x[13:16]
    wm = 0.5 * (last[3:] + w) - x[10:13]
    F = np.eye(15)
    F[0:3, 3:6] = np.eye(3) * dt
    F[3:6, 6:9] = -r0 @ hat(fa) * dt
    F[3:6, 12:15] = -r0 * dt
    F[6:9, 6:9] = _rotvec_to_rot(wm * dt).T
    F[6:9, 9:12] = -np.eye(3) * dt
    Q = np.diag(np.r_[np.zeros(3), np.full(3, (0.05 * dt) ** 2), np.full(3, (0.005 * dt) ** 2),
                      np.full(3, 1e-4 ** 2 * dt), np.full(3, 1e-3 ** 2 * dt)])
    assert np.max(np.abs(P - (F @ P0 @ F.T + Q))) < 1e-15
    # nominal state: trapezoid in attitude and world acceleration
    r1 = r0 @ _rotvec_to_rot(wm * dt)
    acc = 0.5 * (r0 @ (last[:3] - x[13:16]) + r1 @ (f - x[13:16])) + np.array([0.0, 0.0, G])
    assert np.allclose(quat_to_rot(xk[6:10]), r1, atol=1e-14)
    assert np.allclose(xk[3:6], x[3:6] + acc * dt, atol=1e-14)
    assert np.allclose(xk[0:3], x[0:3] + x[3:6] * dt + 0.5 * acc * dt * dt, atol=1e-14)


def test_position_update_kernel_matches_dense_joseph_form():
    rng = np.random.default_rng(8)
    est = Estimator(gravity=G)
    prm = est._prm
    x, P0 = _case(rng)
    pos, vel = x[0:3] + 0.01 * rng.standard_normal(3), x[3:6] + 0.01 * rng.standard_normal(3)
    xk, P = x.copy(), P0.copy()
    E._pos_update(xk, P, pos, vel, prm)
    H = np.hstack([np.eye(6), np.zeros((6, 9))])
    K, Pj = _joseph(P0, H, np.diag(np.r_[POS_STD, VEL_STD] ** 2))
    dx = K @ (np.r_[pos, vel] - x[0:6])
    xr, rr = _injected(x, dx)
    assert np.max(np.abs(P - _reset(Pj, dx[6:9]))) < 1e-15
    assert np.allclose(xk[[0, 1, 2, 3, 4, 5, 10, 11, 12, 13, 14, 15]],
                       xr[[0, 1, 2, 3, 4, 5, 10, 11, 12, 13, 14, 15]], atol=1e-14)
    assert np.allclose(quat_to_rot(xk[6:10]), rr, atol=1e-14)
    assert np.array_equal(P, P.T)


@pytest.mark.parametrize("mode", MODES)
def test_mag_update_kernel_matches_dense_joseph_form(mode):
    rng = np.random.default_rng(9)
    est = Estimator(EstimatorConfig(mag_fusion=mode), gravity=G)
    prm = est._prm
    x, P0 = _case(rng)
    r = quat_to_rot(x[6:10])
    mag = (r @ _rotvec_to_rot(0.03 * rng.standard_normal(3))).T @ MAG_NED
    xk, P = x.copy(), P0.copy()
    E._mag_update(xk, P, mag, prm)
    H = np.zeros((3, 15))
    if mode == "3axis":
        h = r.T @ MAG_NED
        H[:, 6:9] = hat(h)
        K, Pj = _joseph(P0, H, np.eye(3) * 0.003 ** 2)
        dx = K @ (mag - h)
    else:
        H = H[:1]
        H[0, 6:9] = r[2]
        mw = r @ mag
        z = math.atan2(MAG_NED[1], MAG_NED[0]) - math.atan2(mw[1], mw[0])
        K, Pj = _joseph(P0, H, np.eye(1) * (0.003 / math.hypot(MAG_NED[0], MAG_NED[1])) ** 2)
        dx = K[:, 0] * z
    xr, rr = _injected(x, dx)
    assert np.max(np.abs(P - _reset(Pj, dx[6:9]))) < 1e-15
    assert np.allclose(xk[10:16], xr[10:16], atol=1e-14)
    assert np.allclose(quat_to_rot(xk[6:10]), rr, atol=1e-14)
