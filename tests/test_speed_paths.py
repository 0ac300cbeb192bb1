"""The per-sample fast paths against the typed ones they stand beside: the array
step of the flight core and the estimator, the receiver (one system call, the spin and its
self-disabling), the stage clock, the launcher's placement, and ``--profile`` end to end."""

from __future__ import annotations

import json
import socket

import numpy as np
import pytest

from autopilot.core import FlightCore
from autopilot.estimator import Estimator, ImuSample, PositionSample
from autopilot.mavlink import shell
from autopilot.mavlink.shell import Receiver, StageClock
from params import load_airframe
from sim.cli import launcher
from sitl_helpers import children_of_this_process, free_port


def _samples(n: int, seed: int = 3):
    """IMU and position-source samples of a vehicle at rest with noise (position every 5th)."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        t_us = (k + 1) * 4000
        acc = np.array([0.0, 0.0, -9.80665]) + rng.normal(0, 0.05, 3)
        gyr, mag = rng.normal(0, 0.005, 3), np.array([0.21, 0.0, 0.43]) + rng.normal(0, 0.002, 3)
        pos = (rng.normal(0, 0.001, 3), rng.normal(0, 0.01, 3)) if k % 5 == 0 else None
        yield t_us, acc, gyr, mag, pos


def test_step_arrays_is_step_bit_for_bit():
    af = load_airframe("tiltarm")
    typed, arrays = FlightCore(af, "geometric", scenario="eight"), FlightCore(af, "geometric", scenario="eight")
    buf = np.zeros(9)
    for t_us, acc, gyr, mag, pos in _samples(600):
        t = t_us * 1e-6
        a = typed.step(t_us, ImuSample(t, acc, gyr, mag), None if pos is None else PositionSample(t, *pos), None,
                       None, None, 2.5)
        buf[0:3], buf[3:6], buf[6:9] = acc, gyr, mag                    # the shell's one buffer, reused
        b = arrays.step_arrays(t_us, buf[0:3], buf[3:6], buf[6:9], 2.5, *(pos if pos is not None else (None, None)))
        np.testing.assert_array_equal(a.throttle_pct, b.throttle_pct)
        np.testing.assert_array_equal(a.servo_cmd_rad, b.servo_cmd_rad)
    assert typed.ticks == arrays.ticks > 500
    np.testing.assert_array_equal(typed.state.position, arrays.state.position)


def test_estimator_update_arrays_keeps_the_checks():
    est = Estimator()
    with pytest.raises(ValueError, match="non-finite"):
        est.update_arrays(0.004, np.array([np.nan, 0.0, -9.8]), np.zeros(3), np.array([0.2, 0.0, 0.4]))
    with pytest.raises(ValueError, match="does not match"):
        est.update_arrays(0.004, np.array([0.0, 0.0, -9.8]), np.zeros(3), np.array([0.2, 0.0, 0.4]),
                          np.zeros(3), np.zeros(3), 0.5)
    assert not est.initialized


def _pair():
    a, b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    b.bind(("127.0.0.1", 0))
    return a, b


def test_receiver_blocks_with_a_kernel_timeout_and_catches_spinning():
    a, b = _pair()
    try:
        rx = Receiver(a)
        assert a.gettimeout() is None                            # blocking: no poll before a receive
        assert rx.recv(0.01) == (None, None)                     # SO_RCVTIMEO: the timeout passes
        b.sendto(b"x" * 10, a.getsockname())
        assert rx.recv(1.0) == (b"x" * 10, b.getsockname())
        spin = Receiver(a, spin_s=0.002)
        b.sendto(b"abc", a.getsockname())
        assert spin.recv(1.0)[0] == b"abc" and spin.hits == 1    # caught while spinning
        assert spin.recv(0.005) == (None, None) and spin.tries == 2 and spin.hits == 1
        with pytest.raises(ValueError, match="receive spin"):
            Receiver(a, spin_s=1.0)
    finally:
        a.close()
        b.close()


def test_a_spin_that_stops_paying_rests(monkeypatch):
    monkeypatch.setattr(shell, "SPIN_WINDOW", 4)
    monkeypatch.setattr(shell, "SPIN_MIN_HITS", 3)
    monkeypatch.setattr(shell, "SPIN_REST", 5)
    a, b = _pair()
    try:
        rx = Receiver(a, spin_s=0.0005)
        for _ in range(4):                                       # four spins, nothing caught
            assert rx.recv(0.001) == (None, None)
        assert rx.rest == 5 and rx.rests == 1 and rx.spun == 4 and rx.caught == 0
        b.sendto(b"late", a.getsockname())
        assert rx.recv(1.0)[0] == b"late" and rx.rest == 4 and rx.tries == 0   # received blocking
        assert "spin 0 of 4 caught, rested 1x" == rx.spin_summary()
    finally:
        a.close()
        b.close()


def test_stage_clock_accounts_every_ns_once():
    clk = StageClock(("a", "b"))
    x = 0.0
    for _ in range(3):
        for i in range(20000):
            x += i
        clk.mark("a")
        clk.mark("b")
        clk.steps += 1
    split = clk.split_us()
    assert split["a"] > split["b"] >= 0.0
    assert split["total"] == pytest.approx(split["a"] + split["b"])
    clk.reset()
    assert clk.steps == 0 and all(v == 0 for v in clk.ns.values())


def test_placement(monkeypatch):
    monkeypatch.setattr(launcher.os, "sched_getaffinity", lambda pid: {0, 1})
    assert launcher.placement(None) == (False, launcher.LOCKSTEP_SPIN_US)      # lockstep, 2 CPUs
    assert launcher.placement(1.0) == (False, 0.0)                             # real time
    assert launcher.placement(None, pin=True) == (True, 0.0)                   # pinned never spins
    assert launcher.placement(None, spin_us=0.0) == (False, 0.0)
    monkeypatch.setattr(launcher.os, "sched_getaffinity", lambda pid: {1})
    assert launcher.placement(None) == (True, 0.0)                             # one CPU: pinned, blocking


@pytest.mark.e2e
def test_profile_splits_both_processes_by_stage(tmp_path, capsys):
    from autopilot.app import STAGES as FLIGHT_STAGES
    from sim.app import STAGES as PHYSICS_STAGES

    log, aplog = tmp_path / "sim.npz", tmp_path / "ap.npz"
    rc = launcher.launch("tiltarm", "geometric", "eight", hil_port=free_port(), duration=2.0, log=str(log),
                         autopilot_log=str(aplog), extra_sim=["--profile"], extra_autopilot=["--profile"])
    out = capsys.readouterr().out
    assert rc == 0, out
    for path, stages in ((log, PHYSICS_STAGES), (aplog, FLIGHT_STAGES)):
        split = json.loads(str(np.load(path)["profile_us"]))
        assert set(split) == {*stages, "total"}
        assert split["total"] == pytest.approx(sum(split[s] for s in stages))
        assert split["total"] > 0 and split["codec"] > 0 and split["syscalls"] > 0
    assert "autopilot: CPU per sample, us: syscalls" in out and "sim: CPU per sample, us: sensors" in out
    assert children_of_this_process() == []


@pytest.mark.e2e
def test_run_spin_us_sets_both_processes_receive(tmp_path, capsys):
    """``tiltsitl run --spin-us``: 0 blocks at once (no spin line in either exit line); a given
    spin is what both processes do, and they say how it went."""
    import re

    from sim.cli.main import main as tiltsitl

    base = ["run", "--scenario", "hover", "--duration", "1", "--no-logs", "--hil-port"]
    assert tiltsitl([*base, str(free_port()), "--spin-us", "0"]) == 0
    out = capsys.readouterr().out
    assert "sim: " in out and "autopilot: " in out and "caught" not in out
    assert tiltsitl([*base, str(free_port()), "--spin-us", "2000"]) == 0
    out = capsys.readouterr().out
    spins = [(int(a), int(b)) for a, b in re.findall(r"spin (\d+) of (\d+) caught", out)]
    assert len(spins) == 2                             # the physics and the flight stack
    assert all(0 <= a <= b and b >= 250 for a, b in spins), spins    # 1 s at 250 Hz: a spin per step
    assert children_of_this_process() == []


# -- the compiled kernels' cheaper calls (issue 31) ------------------------------------------------

def test_sensor_noise_blocks_are_the_generators_draws_in_order():
    """``Sensors`` draws its normals in blocks: the readings are those of drawing 10 for each
    IMU sample and 6 for each position sample from the generator as they come, across blocks."""
    from sim.sensors import NORMAL_BLOCK, NoiseSpec, Sensors
    from sim.model import initial_state, pack_params

    p = pack_params(load_airframe("tiltarm"))
    x = initial_state(p, position=(1.0, -2.0, -3.0))
    x[10:13] = (0.1, -0.2, 0.3)
    u = np.zeros(p.n_input)
    spec = NoiseSpec()
    sensors = Sensors(spec, np.random.default_rng(11), 9.81)
    ref = np.random.default_rng(11)
    gyro_bias = spec.gyro_bias_rad_s * ref.standard_normal(3)
    ref.standard_normal(3)                                    # the accelerometer's bias
    pos_sigma = np.concatenate([spec.position_m, spec.velocity_m_s])
    n = NORMAL_BLOCK // 16 * 3                                # three blocks' worth
    for k in range(n):
        gyro = sensors.measure_plant(x, u, p)[6:9]
        expected = x[10:13] + gyro_bias + spec.gyro_rad_s * ref.standard_normal(10)[3:6]
        assert np.array_equal(gyro, expected), k
        pos, vel = sensors.position(x)
        noise = pos_sigma * ref.standard_normal(6)
        assert np.array_equal(pos, x[0:3] + noise[0:3]) and np.array_equal(vel, x[3:6] + noise[3:6]), k


@pytest.mark.parametrize("name", ["tiltarm", "tandem", "quadx"])
def test_plant_blob_holds_the_kernel_arrays(name):
    """``PlantParams.blob``, the physics kernels' one argument, unpacks to the eight arrays
    exactly, read-only; ``advance`` (the world's step on it) is ``integrate`` bit for bit."""
    from sim.dynamics import advance, integrate, unpack
    from sim.model import initial_state, pack_params, set_commands
    from sim.world import start_state

    p = pack_params(load_airframe(name))
    views = unpack(p.blob)
    for a, b in zip(views, (p.scalars, p.rotor, p.inertia, p.inertia_inv, p.servo_a, p.servo_b, p.servo_c,
                            p.servo_meta)):
        assert a.shape == b.shape and np.array_equal(a, b)
    assert not p.blob.flags.writeable
    x, thr, tilt, _ = start_state(p, np.array([0.0, 0.0, -2.0]), np.array([1.0, 0.0, 0.0, 0.0]), True)
    u = np.zeros(p.n_input)
    set_commands(p, u, np.concatenate([thr * 1.1, tilt + 0.05]), True)
    x[10:13] = (0.2, -0.1, 0.05)
    ref, _ = integrate(x, u, 1e-3, 10, p)
    assert np.array_equal(advance(x, u, 1e-3, 10, p), ref)
    assert not np.array_equal(ref, x)                 # it moved
    on_ground = initial_state(p)                      # and the ground holds a disarmed vehicle
    assert np.array_equal(advance(on_ground, np.zeros(p.n_input), 1e-3, 10, p)[0:3], on_ground[0:3])


def test_three_by_three_products_match_numpy():
    from autopilot.rotation import mat3_mul, mat3_vec

    rng = np.random.default_rng(4)
    for _ in range(50):
        a, b, v = rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=3)
        np.testing.assert_allclose(mat3_mul(a, b), a @ b, rtol=0, atol=1e-14)
        np.testing.assert_allclose(mat3_vec(a, v), a @ v, rtol=0, atol=1e-14)
        np.testing.assert_allclose(mat3_vec(a, v, True), a.T @ v, rtol=0, atol=1e-14)


def test_wrench_setpoint_of_vector_is_its_views():
    from autopilot.messages import WrenchSetpoint

    v = np.arange(6.0)
    w = WrenchSetpoint.of_vector(0.5, v)
    assert w.vector is v and np.array_equal(w.force, [0, 1, 2]) and np.array_equal(w.torque, [3, 4, 5])
    assert np.array_equal(WrenchSetpoint(t=0.5, force=v[:3], torque=v[3:]).vector, v)


def test_compiled_kernels_divide_by_zero_as_ieee():
    """The project's kernels use numpy's error model (``autopilot.rotation.JIT``): a division by
    zero is inf, not a ZeroDivisionError, and costs no check."""
    import numba as nb

    from autopilot.rotation import JIT

    @nb.njit(**dict(JIT, cache=False))
    def div(a, b):
        return a / b

    assert div(1.0, 0.0) == np.inf


def test_drag_in_floats_is_numpys_bit_for_bit():
    from sim.wind import drag_force_ned

    rng = np.random.default_rng(9)
    for _ in range(2000):
        v, w, c = rng.normal(size=3) * 5.0, rng.normal(size=3) * 3.0, float(rng.uniform(0.001, 0.05))
        rel = v - w
        assert np.array_equal(drag_force_ned(v, w, c), -np.asarray(c) * rel * np.sqrt(float(rel @ rel)))
    np.testing.assert_allclose(drag_force_ned(np.array([3.0, 0.0, 0.0]), np.zeros(3), 0.02), [-0.18, 0.0, 0.0])


@pytest.mark.parametrize("name", ["tiltarm", "tandem"])
def test_servo_outputs_in_floats_are_the_products_bit_for_bit(name):
    """The battery's per-sample servo outputs (``World._tilts``, one state times one coefficient
    per servo in the seed airframes) are the output rows' product, clipped, on 3,000 states
    (some past the mechanical limits); the pack's power model is its formula."""
    from sim.battery import PowerModel
    from sim.world import WorldConfig

    w = WorldConfig(name).build()
    assert w._tilt_terms is not None and len(w._tilt_terms) == w.p.n_tilts
    rng = np.random.default_rng(5)
    x0 = w.x.copy()
    clipped = 0
    for _ in range(3000):
        w.x = x0 + rng.normal(size=x0.shape) * 3e-4
        raw = (w._tilt_rows @ w.x).tolist()
        expected = [min(max(v, lo), hi) for v, lo, hi in zip(raw, w._tilt_lo, w._tilt_hi)]
        assert w._tilts() == expected
        clipped += expected != raw
    assert 100 < clipped < 3000                    # both sides of the limits were tried
    b, af = w.af.battery, w.af
    kq = np.array([r.drag_coef_n_m_s2 for r in af.rotors])
    for _ in range(200):
        speeds, rates = rng.uniform(0, 900, w.p.n_rotors), rng.normal(size=w.p.n_tilts)
        expected = (float(kq @ speeds ** 3) / b.motor_efficiency + b.servo_power_w * af.n_tilts
                    + b.servo_slope_w_per_rad_s * float(np.abs(rates).sum()) + b.avionics_power_w)
        assert PowerModel(b, af)(speeds.tolist(), rates.tolist()) == pytest.approx(expected, rel=1e-13)
    with pytest.raises(ValueError, match="speeds"):
        PowerModel(b, af)([1.0], [0.0] * w.p.n_tilts)
