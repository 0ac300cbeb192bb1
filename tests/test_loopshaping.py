"""The paper's loop-shaping design (§4.5) and the tandem flights."""

import dataclasses
import math

import numpy as np
import pytest

from autopilot.allocation import Allocator
from autopilot.control.loopshaping import LoopShaping, design_channel
from autopilot.messages import Setpoint, VehicleState
from autopilot.rotation import euler_to_quat
from sim.inprocess.fly import fly_scenario
from sim.inprocess.harness import fly
from sim.inprocess.metrics import flight_metrics
from sim.inprocess.scenarios import build_scenario
from sim.model import pack_params


def test_design_reports_42_deg_per_channel(tandem):
    ctrl = LoopShaping(tandem)
    assert [d.name for d in ctrl.designs] == ["roll", "pitch", "yaw", "z"]
    assert [d.f_bw_hz for d in ctrl.designs] == [2.0, 2.0, 0.4, 0.25]
    for d in ctrl.designs:
        assert d.phase_margin_deg == pytest.approx(42.0, abs=1.0)
        # the PI shifts the crossover just above f_bw
        assert d.f_bw_hz < d.crossover_hz < 1.05 * d.f_bw_hz


def test_p_lead_by_hand(tandem):
    # |G K_lead(j w_b)| = 1 with |(1 + 3j) / (1 + j/3)| = 3:  p_lead = J w_b^2 / 3
    for d, j in zip(LoopShaping(tandem).designs, (15.67e-3, 62.68e-3, 75.20e-3, 0.8)):
        wb = 2 * math.pi * d.f_bw_hz
        assert d.p_lead == pytest.approx(j * wb ** 2 / 3, rel=1e-12)
    with pytest.raises(ValueError):
        design_channel("roll", 0.0, 1.0)


def test_outer_loop_maps_acceleration_to_attitude(tandem):
    ctrl = LoopShaping(tandem)
    st = VehicleState(t=0.0, position=np.zeros(3), velocity=np.zeros(3), quaternion=euler_to_quat(0, 0, 0),
                      angular_velocity=np.zeros(3))
    # want 1 m/s^2 east at yaw 0: roll right by a/g; north: pitch down
    rpy = ctrl.attitude_setpoint(st, Setpoint(t=0.0, position=np.zeros(3), acceleration=np.array([0, 1.0, 0])))
    np.testing.assert_allclose(rpy, [1 / 9.81, 0, 0], atol=1e-12)
    rpy = ctrl.attitude_setpoint(st, Setpoint(t=0.0, position=np.zeros(3), acceleration=np.array([1.0, 0, 0])))
    np.testing.assert_allclose(rpy, [0, -1 / 9.81, 0], atol=1e-12)
    rpy = ctrl.attitude_setpoint(st, Setpoint(t=0.0, position=np.zeros(3), acceleration=np.array([50.0, 0, 0])))
    assert rpy[1] == pytest.approx(-math.radians(25))           # limited


def test_wrong_rate_is_refused(tandem):
    ctrl = LoopShaping(tandem, rate_hz=100.0)
    st = lambda t: VehicleState(t=t, position=np.zeros(3), velocity=np.zeros(3),
                                quaternion=euler_to_quat(0, 0, 0), angular_velocity=np.zeros(3))
    spt = Setpoint(t=0.0, position=np.zeros(3))
    ctrl.update(st(0.0), spt)
    with pytest.raises(ValueError, match="discretised for 100 Hz"):
        ctrl.update(st(0.004), spt)


@pytest.mark.parametrize("scenario,limit", [("hover", 0.02), ("eight-level", 0.03)])
def test_tandem_flies(scenario, limit):
    m, log = fly_scenario(scenario, "tandem", "loopshaping")
    assert m["stable"] and not m["throttle_saturated"]
    assert m["pos_err_max_m"] < limit
    assert m["tilt_max_deg"] < 20.0


def test_thesis_motor_lag_breaks_the_2hz_design(tandem):
    """The airframe file's claim: with the thesis' 55 ms motor lag the eight-level diverges."""
    slow = dataclasses.replace(tandem, rotors=tuple(
        dataclasses.replace(r, motor=dataclasses.replace(r.motor, time_constant_s=0.055)) for r in tandem.rotors))
    al = Allocator(tandem)
    truth = pack_params(slow)
    sc = build_scenario("eight-level")
    log = fly(truth, LoopShaping(tandem), al, sc.reference, 20.0, sc.initial_state(truth, al))
    m = flight_metrics(log, sc.ref.bounds)
    assert m["pos_err_max_m"] > 1.0 and m["verdict"] != "stable", m["verdict"]


def test_design_cli(capsys):
    import json
    from sim.cli import main
    assert main(["design", "loopshaping", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert [c["channel"] for c in rep["channels"]] == ["roll", "pitch", "yaw", "z"]
    assert all(abs(c["phase_margin_deg"] - 42.0) <= 1.0 for c in rep["channels"])
    assert main(["design", "loopshaping"]) == 0
    assert "phase margin" in capsys.readouterr().out
