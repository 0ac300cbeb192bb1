"""The verdict of a flight (``sim.inprocess.metrics.judge``): stable within its scenario's bounds,
degraded (finite, a bound exceeded: which, by how much, from when) or lost (divergence, ground
impact, a failed law: when), in ``tiltsitl fly``'s line and JSON, and in a campaign's summary,
which counts what was flown (an interrupted campaign's flights not flown are not failures)."""

import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.references import REFERENCES, Bounds
from params.errors import BadInput
from sim.cli.main import main as tiltsitl
from sim.inprocess.metrics import describe_verdict, judge

BOUNDS = Bounds(0.5, 15.0, 0.2)


def _ticks(n=301, z=-2.5):
    """A 3 s hover at ``z`` sampled at 100 Hz: times, states (position, velocity), setpoints."""
    t = np.arange(n) * 0.01
    xs = np.zeros((n, 13))
    xs[:, 2] = z
    xs[:, 6] = 1.0
    sp = xs[:, 0:3].copy()
    return t, xs, sp


def test_within_every_bound_is_stable():
    t, xs, sp = _ticks()
    v = judge(t, xs, np.full(len(t), 0.1), np.full(len(t), 3.0), sp, BOUNDS)
    assert (v["verdict"], v["stable"], v["exceeded"], v["lost"]) == ("stable", True, [], None)
    assert v["bounds"] == {"pos_err_max_m": 0.5, "att_err_max_deg": 15.0, "final_pos_err_m": 0.2}


def test_a_bound_exceeded_is_degraded_naming_bound_margin_and_time():
    t, xs, sp = _ticks()
    att = np.where(t >= 1.25, 40.0, 2.0)                       # 40 deg from 1.25 s on
    pos = np.where(t >= 2.5, 0.3, 0.0)                         # 0.3 m over the last half second
    v = judge(t, xs, pos, att, sp, BOUNDS)
    assert v["verdict"] == "degraded" and not v["stable"] and v["lost"] is None
    (a, f) = v["exceeded"]
    assert (a["bound"], a["limit"], a["value"], a["from_s"]) == ("att_err_max_deg", 15.0, 40.0, 1.25)
    assert a["by"] == pytest.approx(25.0)
    assert (f["bound"], f["value"], f["from_s"]) == ("final_pos_err_m", 0.3, 2.5)
    assert describe_verdict(v) == ("degraded: attitude error 40.0 deg >= 15 deg (by 25.0) from t = 1.25 s; "
                                   "final position error 0.300 m >= 0.2 m (by 0.100) from t = 2.50 s")


def test_a_non_finite_state_or_a_flyaway_is_lost_with_its_time():
    t, xs, sp = _ticks()
    xs[150:, :] = np.nan
    v = judge(t, xs, np.zeros(len(t)), np.zeros(len(t)), sp, BOUNDS)
    assert v["verdict"] == "lost" and v["lost"] == {"t_s": 1.5, "reason": "diverged: a state is not finite"}
    t, xs, sp = _ticks()
    v = judge(t, xs, np.where(t >= 2.0, 60.0, 0.0), np.zeros(len(t)), sp, BOUNDS)
    assert v["lost"]["t_s"] == 2.0 and "position error over 50 m" in v["lost"]["reason"]


def test_hitting_the_ground_with_the_setpoint_up_is_lost_and_a_landing_is_not():
    t, xs, sp = _ticks()
    fall = t >= 2.0                                  # falls from 2.5 m, on the ground from 2.71 s
    xs[fall, 2] = np.minimum(-2.5 + 0.5 * 9.81 * (t[fall] - 2.0) ** 2, 0.0)
    xs[fall, 5] = np.where(xs[fall, 2] < 0.0, 9.81 * (t[fall] - 2.0), 0.0)
    pos = np.abs(xs[:, 2] - sp[:, 2])
    v = judge(t, xs, pos, np.zeros(len(t)), sp, BOUNDS)
    assert v["verdict"] == "lost" and v["lost"]["t_s"] == pytest.approx(2.72, abs=0.011)
    assert v["lost"]["reason"].startswith("ground impact at 7.0 m/s down, the setpoint 2.5 m above")
    sp[fall, 2] = xs[fall, 2]                        # the same descent, asked for: a landing
    v = judge(t, xs, np.zeros(len(t)), np.zeros(len(t)), sp, BOUNDS)
    assert v["verdict"] == "stable"


def test_a_failed_law_is_lost_at_its_time():
    from autopilot.control.registry import LawFault

    t, xs, sp = _ticks()
    fault = LawFault(t_s=0.42, law="mine", reason="returned NaN", where="mine.py:3")
    v = judge(t, xs, np.zeros(len(t)), np.zeros(len(t)), sp, BOUNDS, fault)
    assert v["lost"] == {"t_s": 0.42, "reason": "the law failed: returned NaN"}


def test_every_builtin_scenario_has_positive_bounds_and_bad_bounds_are_refused():
    for name, build in REFERENCES.items():
        b = build().bounds
        assert 0 < b.final_pos_err_m <= b.pos_err_max_m <= 1.0 and 0 < b.att_err_max_deg <= 45.0, name
    with pytest.raises(BadInput, match="att_err_max_deg must be a positive number"):
        Bounds(0.5, float("nan"), 0.2)


def test_fly_says_degraded_for_a_large_attitude_error_and_lost_for_a_crash(capsys):
    """The issue's flight: motor 2 at 70 % from 5 s, the allocation not told: 79.9 deg of attitude
    error is not "stable" (it was, under the old 90 deg criterion); a whole motor lost crashes."""
    assert tiltsitl(["fly", "eight", "--fault", "motor 2 loss 0.3 at 5", "--fault-unaware"]) == 1
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("eight on tiltarm with geometric: degraded: attitude error 79.9 deg >= 15 deg"), line
    assert "from t = 5.1" in line
    assert tiltsitl(["fly", "eight", "--fault", "motor 2 loss 1.0 at 5", "--fault-unaware"]) == 1
    line = capsys.readouterr().out.splitlines()[0]
    assert "lost at t = 5.8" in line and "ground impact" in line, line
    assert tiltsitl(["fly", "eight"]) == 0
    assert "stable (within 0.5 m, 15 deg, final 0.2 m)" in capsys.readouterr().out


def test_fly_json_carries_the_verdict_and_its_reasons():
    from params.faults import parse_fault
    from sim.inprocess.fly import fly_scenario

    m, log = fly_scenario("eight", "tiltarm", "geometric", faults=[parse_fault("motor 2 loss 0.3 at 5")],
                          fault_aware=False)
    assert m["verdict"] == "degraded" and m["stable"] is False and m["lost"] is None
    (e,) = [e for e in m["exceeded"] if e["bound"] == "att_err_max_deg"]
    assert e["value"] == pytest.approx(m["att_err_max_deg"]) and 79.0 < e["value"] < 81.0
    assert 5.0 < e["from_s"] < 5.5 and m["fault_t_s"] == 5.0
    assert math.isclose(e["by"], e["value"] - 15.0)


def test_an_interrupted_campaign_counts_only_what_it_flew(capsys):
    from params.campaign import load_campaign
    from sim.campaign.plan import expand
    from sim.campaign.results import groups, progress_line, record_verdict, summary

    spec = load_campaign("inertia")
    plans = expand(spec, deep=False)
    ok = {"stable": True, "verdict": "stable", "pos_err_max_m": 0.1, "att_err_max_deg": 2.0,
          "final_pos_err_m": 0.01, "final_att_err_deg": 0.1}
    bad = {**ok, "stable": False, "verdict": "degraded", "att_err_max_deg": 30.0}
    records = {p.id: {"id": p.id, **(bad if k == 45 else ok)} for k, p in enumerate(plans[:57])}
    s = summary(spec, plans, records, "serial", 1, 10.0, 57)
    assert progress_line(s) == "interrupted: 57 of 180 flown, 123 not flown"
    assert s["verdicts"] == {"stable": 56, "degraded": 1, "lost": 0} and s["failed"] == []
    g = groups(plans, records)[2]                              # 20 planned, 17 flown, one degraded
    assert (g["n"], g["done"], g["flown"], g["stable"], g["degraded"], g["lost"]) == (20, 17, 17, 16, 1, 0)
    assert g["stable_fraction"] == pytest.approx(16 / 17)        # over the flown ones, not 16 / 20
    # a group none of whose flights was flown yet has no worst error (not "diverged"), nor plots
    from sim.campaign.results import summary_markdown
    from sim.cli.campaign import print_summary

    g_none = groups(plans, records)[-1]
    assert g_none["flown"] == 0 and g_none["pos_err_max_m"] is None
    rows = [r for r in summary_markdown(spec, s).splitlines() if r.startswith("| ")][1:]
    assert "diverged" not in "".join(rows) and rows[-1].endswith("| — | — | — | — | — | — |")
    assert "| 0.100 | 0.100 | 30.00 | 2.00 | 0.0100 | 0.10 |" in rows[2]
    print_summary(s, Path("/out"))
    shown = capsys.readouterr().out.splitlines()
    assert shown[-2].endswith("none flown yet") and "diverged" not in "".join(shown)
    assert shown[-1] == "wrote /out/results.jsonl, /out/summary.json, /out/summary.md"
    old = {"id": "x", "stable": False, "pos_err_max_m": None}                     # a line of before verdicts
    assert record_verdict(old) == "lost" and record_verdict({**old, "pos_err_max_m": 3.0}) == "degraded"


def test_the_bounds_table_of_the_docs_and_of_fly_help_is_the_scenarios_own(capsys):
    from pathlib import Path

    from autopilot.references import DEFAULT_BOUNDS

    text = (Path(__file__).resolve().parents[1] / "docs" / "verdicts.md").read_text()
    rows = {}
    for line in text.splitlines():
        cells = [c.replace("`", "").strip() for c in line.strip("|").split("|")]
        if len(cells) == 4 and cells[1].endswith(" m") and cells[2].endswith(" deg"):
            rows[cells[0]] = Bounds(float(cells[1][:-2]), float(cells[2][:-4]), float(cells[3][:-2]))
    own = {name: build().bounds for name, build in REFERENCES.items()}
    assert {k: v for k, v in rows.items() if k in own} == own
    assert rows["a flight file, or a user's Reference without bounds"] == DEFAULT_BOUNDS
    with pytest.raises(SystemExit):
        tiltsitl(["fly", "--help"])
    shown = capsys.readouterr().out
    for name, b in own.items():
        row = f"  {name:<18} {b.pos_err_max_m:>4g} m  {b.att_err_max_deg:>3g} deg  final {b.final_pos_err_m:g} m"
        assert row in shown, row
