"""Issue-3 acceptance flights on the in-process harness (1 kHz physics, 100 Hz control).

Each flight runs once per test session (cached); assertions are the issue's numbers.
"""

import json
import math
from functools import lru_cache

import numpy as np
import pytest

from autopilot.rotation import quat_to_rot, rot_to_euler
from sim.cli import main
from sim.inprocess.fly import FLY_KEYS, fly_scenario
from sim.inprocess.results import errors_after


@lru_cache(maxsize=None)
def flight(scenario, controller, noise=None, seed=0):
    return fly_scenario(scenario, "tiltarm", controller, noise, seed)


def test_eight_geometric_and_fl():
    geo, _ = flight("eight", "geometric")
    fl, _ = flight("eight", "fl")
    assert 0.03 <= geo["pos_err_max_m"] <= 0.08        # the servo lag must show
    assert geo["att_err_max_deg"] <= 6.0
    assert fl["pos_err_max_m"] <= 0.25 and fl["att_err_max_deg"] <= 6.0
    assert fl["pos_err_max_m"] / geo["pos_err_max_m"] >= 2.0
    for m in (geo, fl):
        assert m["stable"] and m["tilt_max_deg"] <= 45.0 and not m["throttle_saturated"]
        assert 400.0 <= m["rotor_speed_min_rad_s"] and m["rotor_speed_max_rad_s"] <= 500.0


def test_poly():
    geo, _ = flight("poly", "geometric")
    fl, _ = flight("poly", "fl")
    assert geo["pos_err_max_m"] <= 0.08 and fl["pos_err_max_m"] <= 0.25
    assert geo["att_err_max_deg"] <= 3.0 and fl["att_err_max_deg"] <= 3.0
    assert geo["stable"] and fl["stable"]


def test_poly_lands_and_disarms():
    _, log = flight("poly", "geometric")
    assert log.position[-1, 2] == 0.0 and not log.armed[-1]
    np.testing.assert_allclose(log.position[-1, :2], 0.0, atol=0.01)


def test_hover_attitude_settles():
    _, geo = flight("hover-attitude", "geometric")
    _, fl = flight("hover-attitude", "fl")
    p, a = errors_after(geo, 20.0)
    assert p <= 0.01 and a <= 0.2
    p, a = errors_after(fl, 20.0)
    assert p <= 0.02 and a <= 0.3
    # and the attitude really is roll 15, pitch 25
    np.testing.assert_allclose(np.degrees(rot_to_euler(quat_to_rot(geo.x[-1, 6:10]))), [15, 25, 0], atol=1e-3)


def test_disturbance_rejection():
    _, geo = flight("disturbance", "geometric")
    idx = geo.control_indices()
    k = int(np.searchsorted(geo.t_ctrl, 59.0))
    # no integral action: e_p = F / K_p = 1/12 m per horizontal axis under the force (thesis §4.3)
    np.testing.assert_allclose(geo.x[idx[k], 0:2] - geo.setpoint_position[k, :2], [1 / 12, 1 / 12], atol=2e-3)
    # ... and sin(theta) = tau / K_R = 0.25: 14.5 deg of pitch under the torque
    pitch = math.degrees(rot_to_euler(quat_to_rot(geo.x[-1, 6:10]))[1])
    assert pitch == pytest.approx(14.48, abs=0.1)
    for name in ("fl", "geometric-int"):
        m, _ = flight("disturbance", name)
        assert m["final_pos_err_m"] < 0.01 and m["final_att_err_deg"] < 0.5, name


def test_fl_dynext_flies_the_eight_with_energy_optimisation():
    m, log = flight("eight", "fl-dynext")
    assert m["stable"] and m["pos_err_max_m"] < 0.25 and m["att_err_max_deg"] < 10.0
    assert 400.0 <= m["rotor_speed_min_rad_s"] and m["rotor_speed_max_rad_s"] <= 500.0


@pytest.mark.parametrize("controller", ["geometric", "fl", "geometric-int", "geometric-cone", "fl-dynext"])
def test_thesis_noise_stays_stable(controller):
    m, _ = flight("eight", controller, "thesis", 7)
    quiet, _ = flight("eight", controller)
    assert m["stable"]
    assert m["pos_err_max_m"] < 2.0 * quiet["pos_err_max_m"] + 0.02   # noise degrades, does not destabilise
    assert m["att_err_max_deg"] < quiet["att_err_max_deg"] + 3.0


def test_noise_is_seeded():
    a, la = flight("eight", "geometric", "thesis", 7)
    b, lb = fly_scenario("eight", "tiltarm", "geometric", "thesis", 7)
    np.testing.assert_array_equal(la.x, lb.x)
    c, lc = flight("eight", "geometric", "thesis", 8)
    assert not np.array_equal(la.x, lc.x)


def test_fly_cli_json_and_plot(tmp_path, capsys):
    out = tmp_path / "m.json"
    png = tmp_path / "f.png"
    assert main(["fly", "hover", "--controller", "geometric", "--json", str(out), "--plot", str(png)]) == 0
    res = json.loads(out.read_text())
    assert tuple(res) == FLY_KEYS
    assert res["scenario"] == "hover" and res["stable"] and res["sim_time_s"] == pytest.approx(40.0)
    assert res["pos_err_max_m"] < 0.01
    assert png.stat().st_size > 20_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert "stable" in capsys.readouterr().out


@pytest.mark.parametrize("argv,fragment", [
    (["fly", "loop"], "unknown scenario 'loop'"),
    (["fly", "hover", "--controller", "pid"], "unknown controller 'pid'"),
    (["fly", "hover", "--airframe", "octo"], "unknown airframe 'octo'"),
    (["fly", "hover", "--airframe", "tandem", "--controller", "geometric"], "rank 5"),
])
def test_fly_refusals_exit_2(argv, fragment, capsys):
    assert main(argv) == 2                           # usage errors too: main returns, it does not exit
    assert fragment in capsys.readouterr().err


@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_geometric_laws_keep_robustness_to_inertia_error(tiltarm, scale):
    """Thesis §4.2: the geometric laws tolerate +-20 % of I_b; the integral version keeps that."""
    import dataclasses
    from autopilot.allocation import Allocator
    from autopilot.control import make_controller
    from sim.inprocess.harness import fly
    from sim.inprocess.metrics import flight_metrics
    from sim.inprocess.scenarios import build_scenario
    from sim.model import pack_params
    truth = pack_params(dataclasses.replace(tiltarm, inertia_kg_m2=np.asarray(tiltarm.inertia_kg_m2) * scale))
    al = Allocator(tiltarm)
    sc = build_scenario("eight")
    for law in ("geometric", "geometric-int"):
        nominal, _ = flight("eight", law)
        log = fly(truth, make_controller(law, tiltarm, al), al, sc.reference, sc.duration, sc.initial_state(truth, al))
        m = flight_metrics(log, sc.ref.bounds)
        assert m["stable"], (law, scale)
        assert m["pos_err_max_m"] < 1.5 * nominal["pos_err_max_m"], (law, scale, m["pos_err_max_m"])
        assert m["att_err_max_deg"] < nominal["att_err_max_deg"] + 2.0, (law, scale)
