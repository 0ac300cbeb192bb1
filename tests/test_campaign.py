"""Campaigns in-process: Appendix B as data, the spec format and its errors, the
expansion (ids, seeds), the truth perturbations, and the campaign flight against the seeds:
the same numbers as ``tiltsitl fly``, the thesis §4.3 steady errors from first principles."""

import json
import math

import numpy as np
import pytest

from params import load_airframe
from params.campaign import CampaignSpecError, builtin_campaigns, load_campaign, load_inertia_sets
from sim.campaign.flight import FlightPlan, Lockstep, default_parameters, fly_plan, truth_airframe
from sim.campaign.plan import expand, plan_from_record, defining_part
from sim.cli.main import main as tiltsitl

NOMINAL = np.array([0.0074, 0.0074, 0.05])


# -- Appendix B ----------------------------------------------------------------------------------

def test_appendix_b_tables_are_the_thesis_values_in_their_ranges():
    sets = load_inertia_sets()
    assert list(sets) == ["B.1", "B.2", "B.3"]
    assert [s.range_pct for s in sets.values()] == [10.0, 15.0, 20.0]
    # spot values read off the thesis' Tables B.1-B.3 (columns I_b 1, I_b 16, I_b 20)
    assert sets["B.1"].diagonals[0] == (0.0079, 0.0080, 0.0463)
    assert sets["B.2"].diagonals[15] == (0.0085, 0.0073, 0.0442)
    assert sets["B.3"].diagonals[19] == (0.0069, 0.0077, 0.0445)
    for s in sets.values():
        dev = np.abs(np.array(s.diagonals) / NOMINAL - 1.0)
        assert len(s.diagonals) == 20
        assert dev.max() <= s.range_pct / 100 + 0.0051 / 0.74      # the tables round to 1e-4 kg m^2
    # the sets are what their captions say: each reaches beyond the range of the one before
    spread = [np.abs(np.array(s.diagonals) / NOMINAL - 1.0).max() for s in sets.values()]
    assert spread[0] < 0.10 + 1e-3 and 0.12 < spread[1] < 0.15 + 1e-3 and 0.17 < spread[2] < 0.20 + 1e-3


# -- the spec format -----------------------------------------------------------------------------

BASE = """scenario = "hover"
laws = ["geometric"]
feedback = "truth"
duration_s = 2.0
"""


def _spec(tmp_path, text, name="user.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("extra, key, what", [
    ("colour = 3\n", "colour", "unknown key"),
    ("[[dimensions]]\nkind = \"uniform\"\nparameter = \"mass_scale\"\nlow = 1.2\nhigh = 0.8\n",
     "dimensions[0].high", "must be above low"),
    ("[[dimensions]]\nkind = \"normal\"\nparameter = \"mass_scale\"\nmean = 1.0\nstd = 0.0\n",
     "dimensions[0].std", "out of range"),
    ("[[dimensions]]\nkind = \"gaussian\"\nparameter = \"mass_scale\"\n", "dimensions[0].kind", "must be one of"),
    ("[[dimensions]]\nkind = \"uniform\"\nparameter = \"mass\"\nlow = 0.9\nhigh = 1.1\n",
     "dimensions[0].parameter", "unknown parameter"),
    ("[[dimensions]]\nkind = \"uniform\"\nparameter = \"mass_scale\"\nlow = 0.9\nhigh = 1.1\nspread = 2\n",
     "dimensions[0].spread", "unknown key"),
    ("[[dimensions]]\nkind = \"grid\"\nparameter = \"kt_scale\"\nvalues = []\n", "dimensions[0].values", "empty"),
    ("[[dimensions]]\nkind = \"sets\"\nsource = \"appendix_b\"\nnames = []\n", "dimensions[0].names", "empty"),
    ("[[dimensions]]\nkind = \"sets\"\nsource = \"appendix_b\"\nnames = [\"B.4\"]\n",
     "dimensions[0].names[0]", "unknown set"),
    ("[[dimensions]]\nkind = \"seeds\"\nn = 0\n", "dimensions[0].n", "integer in [1"),
    ("[fixed]\nkt_scale = 9.0\n", "fixed.kt_scale", "[0.2, 5]"),
    ("samples = 10\n", "samples", "no dimension is a distribution"),
    ("delay_samples = [0, -1]\n", "delay_samples", "integers in [0, 100]"),
    ("[[dimensions]]\nkind = \"faults\"\nvalues = [\"none\", \"motor 1 explode at 3\"]\n", "dimensions[0].values[1]",
     "a motor fault is one of"),
    ("[[dimensions]]\nkind = \"faults\"\nvalues = [\"none\", \"none\"]\n", "dimensions[0].values", "twice"),
    ("[[dimensions]]\nkind = \"faults\"\nvalues = [3]\n", "dimensions[0].values[0]", "a fault text"),
])
def test_bad_specs_are_refused_naming_file_and_key(tmp_path, extra, key, what):
    p = _spec(tmp_path, BASE + extra)
    with pytest.raises(CampaignSpecError) as err:
        load_campaign(str(p))
    msg = str(err.value)
    assert str(p) in msg and f"'{key}'" in msg and what in msg, msg


@pytest.mark.parametrize("text, key, what", [
    (BASE.replace('["geometric"]', '[]'), "laws", "empty"),
    (BASE.replace('["geometric"]', '["geometric", "pid"]'), "laws[1]", "unknown controller 'pid'"),
    (BASE.replace('"hover"', '"loop"'), "scenario", "unknown scenario"),
    (BASE.replace('["geometric"]', '["fl-dynext"]'), "laws[0]", "needs an airborne start"),
    (BASE.replace("duration_s = 2.0", "duration_ms = 2000"), "duration_ms", "did you mean 'duration_s'"),
])
def test_the_cli_exits_2_naming_file_and_key(tmp_path, capsys, text, key, what):
    p = _spec(tmp_path, text)
    assert tiltsitl(["campaign", "run", str(p), "--engine", "serial", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and f"'{key}'" in err and what in err and "Traceback" not in err, err
    assert not (tmp_path / "o" / "results.jsonl").exists()


def test_unknown_campaign_and_missing_file_exit_2(tmp_path, capsys):
    assert tiltsitl(["campaign", "run", "inertial"]) == 2
    assert "unknown campaign 'inertial'" in capsys.readouterr().err
    assert tiltsitl(["campaign", "run", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


# -- the built-ins and their expansion ---------------------------------------------------------------

def test_builtin_campaigns_and_their_flight_counts(capsys):
    assert set(builtin_campaigns()) == {"inertia", "noise", "disturbance", "montecarlo", "faults", "faults-hover",
                                        "aero-leg", "aero-leg-tandem", "aero-turn", "aero-turn-tandem"}
    assert tiltsitl(["campaign", "list", "--json"]) == 0
    counts = {r["name"]: r["flights"] for r in json.loads(capsys.readouterr().out)}
    assert counts == {"inertia": 180, "noise": 120, "disturbance": 45, "montecarlo": 300, "faults": 200,
                      "faults-hover": 200, "aero-leg": 80, "aero-leg-tandem": 20, "aero-turn": 80,
                      "aero-turn-tandem": 20}
    assert len(expand(load_campaign("inertia"), delays=[0, 1, 2], deep=False)) == 540
    assert len(expand(load_campaign("montecarlo"), n=7, deep=False)) == 21


def test_inertia_flights_take_the_appendix_b_tensors():
    plans = expand(load_campaign("inertia"), deep=False)
    sets = load_inertia_sets()
    assert [p.coords["law"] for p in plans[::60]] == ["fl", "geometric", "geometric-cone"]
    for p in plans[:60]:
        diag = sets[p.coords["set"]].diagonals[p.coords["sample"] - 1]
        assert (p.params["ixx_kg_m2"], p.params["iyy_kg_m2"], p.params["izz_kg_m2"]) == diag
        af = truth_airframe(load_airframe("tiltarm"), p.params)
        np.testing.assert_array_equal(np.diag(af.inertia_kg_m2), diag)


def test_ids_are_stable_and_seeds_come_from_seedsequence_spawn():
    spec = load_campaign("montecarlo")
    a = expand(spec, n=5, deep=False)
    b = expand(spec, n=8, deep=False)
    assert len({p.id for p in b}) == 24
    assert {p.id for p in a} <= {p.id for p in b}            # --n 8 after --n 5: only the new draws
    for k in (0, 3):
        child = np.random.SeedSequence(spec.seed).spawn(8)[k]
        assert a[k].seed == int(child.spawn(2)[1].generate_state(1)[0])
        assert a[k].seed == a[5 + k].seed == a[10 + k].seed   # every law flies the same draw and noise
        assert a[k].params == {**a[5 + k].params}
    draws = np.array([[p.params["mass_scale"], p.params["wind_from_deg"]] for p in b[:8]])
    assert np.all((0.9 <= draws[:, 0]) & (draws[:, 0] <= 1.1)) and np.all((draws[:, 1] >= 0) & (draws[:, 1] < 360))
    assert len(set(draws[:, 0])) == 8
    c = expand(spec, n=5, seed=1, deep=False)
    assert {p.id for p in c}.isdisjoint({p.id for p in a})


def test_a_record_rebuilds_its_plan():
    spec = load_campaign("disturbance")
    plans = expand(spec, deep=False)
    p = plans[7]
    record = json.loads(json.dumps({"id": p.id, **p.coords, "seed": p.seed, "stable": True}))
    q = plan_from_record(defining_part(spec, p.duration_s), record)
    assert q == p
    record["sample"] = 3
    with pytest.raises(CampaignSpecError, match="hash to"):
        plan_from_record(defining_part(spec, p.duration_s), record)


# -- the truth perturbations -------------------------------------------------------------------------

def test_servo_perturbation_moves_the_complex_pair_and_keeps_the_dc_gain(tiltarm):
    p = default_parameters()
    p.update(servo_wn_scale=1.2, servo_zeta_scale=0.8, mass_scale=1.1, kt_scale=0.9, arm_scale=1.02,
             motor_tau_scale=1.25)
    af = truth_airframe(tiltarm, p)
    s0, s1 = tiltarm.servos["hs485hb"], af.servos["hs485hb"]
    pair0 = [r for r in np.roots(s0.denominator) if r.imag > 0][0]
    pair1 = [r for r in np.roots(s1.denominator) if r.imag > 0][0]
    assert abs(pair1) == pytest.approx(1.2 * abs(pair0), rel=1e-9)
    assert -pair1.real / abs(pair1) == pytest.approx(0.8 * -pair0.real / abs(pair0), rel=1e-9)
    real0 = [r for r in np.roots(s0.denominator) if abs(r.imag) < 1e-9]
    real1 = [r for r in np.roots(s1.denominator) if abs(r.imag) < 1e-9]
    assert real1 == pytest.approx(real0, rel=1e-9)
    assert s1.dc_gain == pytest.approx(s0.dc_gain, rel=1e-12)
    assert af.rotors[2].tilt.servo is s1
    assert af.mass_kg == pytest.approx(1.9 * 1.1)
    assert af.rotors[0].thrust_coef_n_s2 == pytest.approx(0.9 * 2.4619e-5)
    np.testing.assert_allclose(af.rotors[1].position_m, [0.0, 0.2805, 0.0])
    assert af.rotors[3].motor.time_constant_s == pytest.approx(0.055 * 1.25)


def _plan(scenario, law, duration, feedback="truth", **params):
    p = default_parameters()
    p.update(params)
    return FlightPlan("t", "tiltarm", scenario, law, feedback, 100.0, duration, (2.0, 90.0, 0.5), p, {}, 11)


def test_the_wind_blows_from_its_direction_through_the_drag_area(tiltarm):
    world = Lockstep(_plan("hover", "geometric", 1.0, wind_speed_m_s=5.0, wind_from_deg=90.0), tiltarm).world
    world.air = world.wind.step()                       # the period's sample (no gusts: the mean)
    np.testing.assert_allclose(world.air, [0.0, -5.0, 0.0], atol=1e-15)
    world.x[3:6] = 0.0
    force, torque = world.external(0.0)
    np.testing.assert_allclose(force, [0.0, -0.5 * 1.225 * 0.04 * 25.0, 0.0], atol=1e-12)   # from east: west
    world.x[3:6] = [0.0, -5.0, 0.0]                      # moving with the air: no drag
    np.testing.assert_allclose(world.external(0.0)[0], 0.0, atol=1e-12)
    np.testing.assert_array_equal(torque, 0.0)


# -- the campaign flight against the seeds ---------------------------------------------------------------

def test_a_nominal_campaign_flight_is_the_tiltsitl_fly_flight():
    """The flight core in the campaign's lockstep flies the harness' flight (`tiltsitl fly`): the
    same figures to round-off (the airborne start is the truth's trim there, the allocation's
    here: the same point solved by two solvers, equal to ~1e-13)."""
    from sim.inprocess.fly import fly_scenario

    ref, _ = fly_scenario("hover-attitude", "tiltarm", "geometric")
    got, _ = fly_plan(_plan("hover-attitude", "geometric", 30.0))
    for k in ref:
        if k not in ("wall_time_s", "seed", "bounds", "exceeded"):   # judged against the campaign's criteria
            if isinstance(ref[k], float):
                assert got[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), k
            else:
                assert got[k] == ref[k], k


def test_thesis_4_3_geometric_steady_errors_from_first_principles_and_fl_integrates_them_away():
    """Thesis §4.3: a constant world force F, then a constant body torque tau on the hover. The
    geometric law (3.16)-(3.17) settles where its terms balance them: k_x |e_p| = |F| and
    k_R |e_R| = |tau| with e_R = vee(R_d^T R - R^T R_d) / 2, |e_R| = sin(angle): the position error
    sqrt(2)/12 m and the attitude error asin(0.1/0.4) = 14.48 deg (k_x = 12, k_R = 0.4, Table 3.1).
    The FL law's integral action (2.45) brings the position error to zero."""
    geo, _ = fly_plan(_plan("disturbance", "geometric", 35.0, force_n=(1.0, 1.0, 0.0), force_from_s=10.0,
                            torque_n_m=(0.0, 0.1, 0.0), torque_from_s=20.0))
    assert geo["final_pos_err_m"] == pytest.approx(math.sqrt(2.0) / 12.0, rel=2e-3)
    assert geo["final_att_err_deg"] == pytest.approx(math.degrees(math.asin(0.1 / 0.4)), rel=2e-3)
    fl, _ = fly_plan(_plan("disturbance", "fl", 60.0, force_n=(1.0, 1.0, 0.0), force_from_s=30.0))
    assert fl["final_pos_err_m"] < 2e-3
    assert fl["pos_err_max_m"] > 0.02                   # the force did push it


def test_an_extra_delay_shifts_the_commands_by_its_samples(tiltarm):
    """With d samples of extra delay the physics gets the core's command of sample k at sample
    k + d; before that, the airborne start's hover trim (the truth's, as ``python -m sim --airborne``)."""
    from sim.model import pack_params
    from sim.trim import hover_trim

    _, log0 = fly_plan(_plan("hover-attitude", "fl", 6.0))
    _, log3 = fly_plan(_plan("hover-attitude", "fl", 6.0, delay_samples=3))
    trim = hover_trim(pack_params(tiltarm)).throttle_pct
    np.testing.assert_array_equal(log3.throttle_pct[:3], np.tile(trim, (3, 1)))
    np.testing.assert_array_equal(log3.throttle_pct[3], log0.throttle_pct[0])   # the same first sample
    assert not np.array_equal(log0.throttle_pct[0], trim)


def test_estimator_feedback_flies_on_the_sitls_sensors(tiltarm):
    """``feedback = "estimator"``: the flight core's estimator on the SITL's IMU (every sample)
    and position source (50 Hz); the tilted hover is held within the SITL's own bounds."""
    p = default_parameters()
    plan = FlightPlan("e", "tiltarm", "hover-attitude", "geometric", "estimator", 250.0, 6.0, (2.0, 90.0, 0.5),
                      p, {}, 5)
    m, log = fly_plan(plan)
    assert m["stable"] and m["pos_err_max_m"] < 0.05 and m["att_err_max_deg"] < 5.0
    assert len(log.t_ctrl) == 1475 and log.t_ctrl[0] == pytest.approx(0.1)   # after its 0.1 s of initialisation
    quiet, _ = fly_plan(plan._replace(params={**p, "noise_scale": 0.0}))
    assert quiet["pos_err_rms_m"] < m["pos_err_rms_m"]          # the noise is there, and scaled


def test_a_flight_that_raises_is_recorded_failed_and_the_campaign_goes_on(tmp_path):
    from sim.campaign.runner import run_campaign

    spec = load_campaign("disturbance")
    plans = expand(spec, deep=False)[:3]
    plans = [p._replace(duration_s=0.5) for p in plans]
    bad = plans[1]._replace(params={**plans[1].params, "servo_zeta_scale": float("nan")})
    meta = {"defining": {"x": 1}}
    res = run_campaign(spec, [plans[0], bad, plans[2]], meta, tmp_path / "o", "serial", progress=False, plots=False)
    s = res.summary
    assert s["done"] == 3 and len(s["failed"]) == 1 and s["failed"][0]["id"] == bad.id
    assert "ValueError" in s["failed"][0]["error"] or "LinAlgError" in s["failed"][0]["error"]
    lines = [json.loads(x) for x in (tmp_path / "o" / "results.jsonl").read_text().splitlines()]
    assert [("error" in r) for r in lines] == [False, True, False]
    assert "pos_err_max_m" not in lines[1] and lines[2]["stable"] in (True, False)


def test_the_faults_dimension_and_the_flights_it_makes():
    plans = expand(load_campaign("faults"), deep=False)
    assert len(plans) == 4 * 25 * 2
    faults = {tuple(p.coords["faults"]) for p in plans}
    assert () in faults and ("servo 3 stuck 0deg at 10",) in faults and ("motor 4 off at 10",) in faults
    assert {p.coords["fault_aware"] for p in plans} == {0.0, 1.0}
    pick = {(tuple(p.coords["faults"]), p.coords["fault_aware"]): p for p in plans if p.law == "geometric"}
    aware, log = fly_plan(pick[(("servo 3 stuck 0deg at 10",), 1.0)])
    unaware, _ = fly_plan(pick[(("servo 3 stuck 0deg at 10",), 0.0)])
    healthy, healthy_log = fly_plan(pick[((), 1.0)])
    # the flight's log has its fault at its time, as `tiltsitl fly`'s (replay --plot marks it)
    assert [(t, f.describe()) for t, f, _ in log.faults] == [(10.0, "servo 3 stuck 0deg")] and not healthy_log.faults
    # the campaign's criteria: 0.5 m, 20 deg, 0.2 m at the end (against the levelled reference)
    assert aware["stable"] and aware["pos_err_max_m"] < healthy["pos_err_max_m"] + 0.01
    assert not unaware["stable"]
