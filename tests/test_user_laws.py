"""Your own law, flown everywhere: the template written outside the package and changed
by hand flies in process; ``controller check`` runs the contract; bad laws are one line and
exit 2 before any work; a throwaway law registered from a temporary module (an entry point) is
seen by the CLI, the PARAM table and the campaign spec; a law that raises at t = 3 s ends its
campaign flight as failed naming the line, and in the SITL's flight core the hover fallback lands
the vehicle."""

import json
import re
import textwrap

import numpy as np
import pytest

from autopilot.control import load_law, registry
from law_helpers import write_mylaw, write_raiser
from sim.cli.main import main as tiltsitl


def _json(capsys) -> dict:
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def mylaw(tmp_path_factory):
    """The template, written in a folder outside the package, changed by hand: its position gain
    raised from 4 to 5 and a declared altitude offset ``MYLAW_DZ`` added to the setpoint."""
    return write_mylaw(tmp_path_factory.mktemp("laws"), kp=5.0)


def test_the_template_changed_by_hand_flies_the_eight_in_process(mylaw, capsys):
    assert tiltsitl(["fly", "eight", "--controller", mylaw, "--json"]) == 0
    m = _json(capsys)
    assert m["controller"] == "mylaw" and m["stable"]
    assert 0.02 < m["pos_err_max_m"] < 0.12 and 1.0 < m["att_err_max_deg"] < 8.0     # a PD law's eight
    # its declared parameter set from the command line: the eight flown 0.3 m higher
    # (0.3 m above the setpoint is not where the eight asks: degraded, its final bound of 0.2 m exceeded)
    assert tiltsitl(["fly", "eight", "--controller", mylaw, "--param", "MYLAW_DZ=-0.3", "--json"]) == 1
    high = _json(capsys)
    assert 0.29 < high["final_pos_err_m"] < 0.31 and high["pos_err_rms_m"] > 0.25
    assert high["verdict"] == "degraded" and "final_pos_err_m" in [e["bound"] for e in high["exceeded"]]


def test_the_template_passes_the_contract_and_a_stateful_law_without_reset_fails_it(mylaw, tmp_path, capsys):
    assert tiltsitl(["controller", "check", mylaw, "--json"]) == 0
    rep = _json(capsys)
    assert rep["ok"] and [c["check"] for c in rep["checks"]] == ["builds", "trim", "bounded", "time", "deterministic",
                                                                 "reset", "parameters"]
    assert rep["source"]["kind"] == "file" and len(rep["source"]["sha256"]) == 64
    assert 0.0 < rep["call_us_median"] < 1000.0
    bad = tmp_path / "leaky.py"
    bad.write_text(textwrap.dedent('''
        import numpy as np
        from autopilot.control import control_law
        from autopilot.messages import WrenchSetpoint

        @control_law("leaky", "an integrator that reset() forgets", full_actuation=True)
        class Leaky:
            def __init__(self, airframe):
                self.w = airframe.mass_kg * airframe.gravity_m_s2
                self.acc = 0.0
            def reset(self):
                pass
            def update(self, state, sp):
                self.acc += 1e-3 * float(sp.position[2] - state.position[2])
                return WrenchSetpoint(t=state.t, force=np.array([0.0, 0.0, -self.w + self.acc]), torque=np.zeros(3))
        '''))
    assert tiltsitl(["controller", "check", f"{bad}:Leaky", "--json"]) == 1
    failed = {c["check"] for c in _json(capsys)["checks"] if not c["ok"]}
    assert failed == {"reset"}


@pytest.mark.parametrize("body, cls, what", [
    ("def broken(:\n", "X", r"broken\.py:1: SyntaxError"),
    ("import numpy\nraise RuntimeError('no licence')\n", "X", r"broken\.py:2: RuntimeError: no licence"),
    ("class X:\n    pass\n", "Y", "no class Y in"),
    ("class X:\n    pass\n", "X", "class X has no law declaration: decorate it with @control_law"),
    ("from autopilot.control import control_law\n@control_law('x', 'no update')\nclass X:\n"
     "    def reset(self):\n        pass\n", "X", r"lacks the method\(s\) update"),
    ("from autopilot.control import Param, control_law\n@control_law('x', 'bad', parameters=[Param('X_KP', 9.0, 0.0, "
     "1.0)])\nclass X:\n    pass\n", "X", r"parameter X_KP: default 9.0 outside \[0.0, 1.0\]"),
])
def test_a_bad_law_is_one_line_and_exit_2_before_any_work(tmp_path, capsys, body, cls, what):
    path = tmp_path / "broken.py"
    path.write_text(body)
    assert tiltsitl(["fly", "hover", "--controller", f"{path}:{cls}"]) == 2
    err = capsys.readouterr().err
    assert re.search(what, err) and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_law_that_needs_full_actuation_is_refused_on_the_tandem(mylaw, capsys):
    assert tiltsitl(["fly", "hover", "--airframe", "tandem", "--controller", mylaw]) == 2
    assert "needs a fully actuated airframe" in capsys.readouterr().err


THROWAWAY = '''
import numpy as np
from autopilot.control import Param, control_law
from autopilot.messages import WrenchSetpoint
from autopilot.rotation import vee


@control_law("throwaway", "a throwaway PD law from a temporary module", full_actuation=True,
             parameters=[Param("THR_KP", 4.0, 0.0, 50.0, "1/s^2", "position gain", option="kp")])
class Throwaway:
    def __init__(self, airframe, kp=4.0):
        self.m, self.g, self.j, self.kp = airframe.mass_kg, airframe.gravity_m_s2, np.array(airframe.inertia_kg_m2), kp

    def reset(self):
        pass

    def update(self, state, sp):
        r = state.rotation
        acc = self.kp * (sp.position - state.position) + 4.0 * (sp.velocity - state.velocity) - [0.0, 0.0, self.g]
        e_r = 0.5 * vee(sp.rotation.T @ r - r.T @ sp.rotation)
        return WrenchSetpoint(t=state.t, force=self.m * r.T @ acc,
                              torque=self.j @ (-25.0 * e_r - 10.0 * state.angular_velocity))
'''


@pytest.fixture
def throwaway(tmp_path, monkeypatch):
    """A module on the path and a distribution that declares it in the entry-point group."""
    (tmp_path / "throwaway_law.py").write_text(THROWAWAY)
    dist = tmp_path / "throwaway_law-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: throwaway-law\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[tiltsitl.controllers]\nthrowaway = throwaway_law:Throwaway\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.refresh()
    yield tmp_path
    registry.refresh()


def test_a_registered_throwaway_law_is_seen_by_the_cli_the_param_table_and_the_campaign(throwaway, tiltarm, capsys):
    from autopilot.core import FlightCore
    from params.campaign import parse_campaign
    from sim.campaign.plan import expand

    assert tiltsitl(["controller", "list", "--json"]) == 0
    laws = {r["name"]: r for r in _json(capsys)}
    assert laws["throwaway"]["source"]["kind"] == "entry point" and laws["geometric"]["source"]["kind"] == "builtin"
    with pytest.raises(SystemExit) as done:
        tiltsitl(["fly", "--help"])
    assert done.value.code == 0
    assert "throwaway: a throwaway PD law from a temporary module" in " ".join(capsys.readouterr().out.split())
    # the PARAM table: its gain is served and set like the stack's own
    core = FlightCore(tiltarm, "throwaway", 250.0)
    assert "THR_KP" in core.params and "GEO_KP" not in core.params
    assert core.params.index("THR_KP") == len([s for s in core.params.specs if s.kind == "commander"])
    assert core.set_parameter("THR_KP", 7.5) == "" and core.ctrl.kp == 7.5
    assert "out of range" in core.set_parameter("THR_KP", 99.0) and core.ctrl.kp == 7.5
    # a campaign spec names it
    spec = parse_campaign({"scenario": "hover", "laws": ["throwaway", "geometric"], "feedback": "truth",
                           "duration_s": 1.0}, "t.toml", "t")
    plans = expand(spec)
    assert [p.coords["law"] for p in plans] == ["throwaway", "geometric"] and plans[0].law_code is None
    # and an in-process flight with its gain from --param
    assert tiltsitl(["fly", "hover", "--controller", "throwaway", "--param", "THR_KP=6", "--json"]) == 0
    m = _json(capsys)
    assert m["stable"] and m["controller"] == "throwaway" and m["pos_err_max_m"] < 0.2


@pytest.fixture
def raiser(tmp_path):
    return write_raiser(tmp_path)


def test_a_law_that_raises_at_3_s_ends_its_campaign_flight_naming_the_line(raiser, tmp_path, capsys):
    spec, where = raiser
    toml = tmp_path / "raise.toml"
    toml.write_text(f'scenario = "hover-attitude"\nlaws = ["{spec}", "geometric"]\nfeedback = "truth"\n'
                    'duration_s = 5.0\nrate_hz = 100.0\n')
    out = tmp_path / "out"
    assert tiltsitl(["campaign", "run", str(toml), "--engine", "serial", "--out", str(out), "--quiet",
                     "--no-plots"]) == 0
    lines = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    by_law = {r["law"]: r for r in lines}
    bad, good = by_law["raiser"], by_law["geometric"]
    assert bad["stable"] is False and "error" not in bad
    assert bad["law_fault"]["t_s"] == pytest.approx(3.0) and bad["law_fault"]["where"] == where
    assert bad["law_fault"]["reason"] == "ZeroDivisionError: float division by zero"
    assert good["stable"] is True and "law_fault" not in good           # the campaign went on
    meta = json.loads((out / "campaign.json").read_text())
    src = meta["defining"]["laws"]["raiser"]
    assert src["kind"] == "file" and src["path"] == where.rsplit(":", 1)[0] and len(src["sha256"]) == 64
    # in process: the flight ends there, exit 1, the reason printed
    assert tiltsitl(["fly", "hover-attitude", "--controller", spec]) == 1
    text = capsys.readouterr().out
    assert f"controller 'raiser' failed at t = 3.000 s: ZeroDivisionError: float division by zero ({where})" in text


def test_the_flight_core_falls_back_to_the_hover_law_and_lands(raiser, tiltarm):
    """The SITL's policy (``on_law_fault="fallback"``), flown by the campaign's in-memory lockstep
    on the estimator: the fault at 3 s of a tilted hover, a critical STATUSTEXT, hover-hold flies
    and the vehicle lands and disarms."""
    from autopilot.modes import Mode, Severity
    from sim.campaign.flight import FlightPlan, Lockstep, default_parameters

    spec, where = raiser
    info = load_law(spec)
    plan = FlightPlan("x", "tiltarm", "hover-attitude", info.spec, "estimator", 250.0, 30.0, (1.0, 90.0, 1.0),
                      default_parameters(), {"law": "raiser"}, 3, (info.source.text, info.source.sha256))
    flight = Lockstep(plan, tiltarm)
    flight.core.on_law_fault = "fallback"
    log = flight.run()
    core = flight.core
    assert [f.t_s for f in core.law_faults] == [pytest.approx(3.0)] and core.fallback.name == "hover-hold"
    assert log.law_fault is None and np.all(np.isfinite(log.x))
    said = [t for sev, t in core.commander.messages if sev is Severity.CRITICAL]
    assert any(f"failed at t = 3.000 s: ZeroDivisionError: float division by zero ({where}); flying hover-hold, "
               "landing" in t for t in said), said
    assert core.commander.mode is Mode.DISARMED
    assert abs(log.x[-1, 2]) < 0.05 and np.linalg.norm(log.x[-1, 0:2]) < 0.3       # on the ground, near home


def test_a_campaign_fixes_and_varies_a_laws_declared_parameter(mylaw, tmp_path, capsys):
    toml = tmp_path / "gains.toml"
    toml.write_text(f'scenario = "hover-attitude"\nlaws = ["{mylaw}"]\nfeedback = "truth"\nduration_s = 8.0\n'
                    'rate_hz = 100.0\n[fixed]\nMYLAW_KP = 6.0\n[[dimensions]]\nkind = "grid"\n'
                    'parameter = "MYLAW_DZ"\nvalues = [0.0, -0.4]\n')
    out = tmp_path / "out"
    assert tiltsitl(["campaign", "run", str(toml), "--engine", "serial", "--out", str(out), "--quiet",
                     "--no-plots"]) == 0
    lines = sorted((json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()),
                   key=lambda r: -r["MYLAW_DZ"])
    assert [r["MYLAW_DZ"] for r in lines] == [0.0, -0.4]
    assert lines[0]["final_pos_err_m"] < 0.02 and 0.39 < lines[1]["final_pos_err_m"] < 0.41   # 0.4 m higher
    assert json.loads((out / "campaign.json").read_text())["defining"]["fixed"] == {"MYLAW_KP": 6.0}
    rid = lines[1]["id"]
    assert tiltsitl(["campaign", "replay", str(out), rid]) == 0                 # the coordinate replays
    capsys.readouterr()
    for fixed, what in (("MYLAW_KP = 999.0", "MYLAW_KP: 999 out of range [0, 100]"),
                        ("GEO_KP = 5.0", "GEO_KP is not a parameter of law 'mylaw'")):
        toml.write_text(f'scenario = "hover"\nlaws = ["{mylaw}"]\nfeedback = "truth"\nduration_s = 1.0\n'
                        f'[fixed]\n{fixed}\n')
        assert tiltsitl(["campaign", "run", str(toml), "--engine", "serial", "--out", str(tmp_path / "x")]) == 2
        assert what in capsys.readouterr().err


def test_analyze_margins_linearizes_a_users_law_at_hover(mylaw, capsys):
    """The closed loop of the template at hover (rigid body, motor lag on the wrench): the PD
    gains give each translational loop s^2 + 4 s + 5 (kp 5, kd 4 of the hand-changed template),
    so a crossover near sqrt(kp) / 2 pi and every closed-loop eigenvalue in the left half-plane."""
    assert tiltsitl(["analyze", "margins", "--controller", mylaw, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["airframe"] == "tiltarm" and doc["controller"] == "mylaw" and doc["stable"]
    ch = {c["name"]: c for c in doc["channels"]}
    assert set(ch) == {"F_x", "F_y", "F_z", "L", "M", "N"} and all(c["stable"] for c in ch.values())
    assert 0.4 < ch["F_z"]["crossover_hz"] < 1.0 and ch["F_z"]["phase_margin_deg"] > 45.0
    eig = np.array(doc["closed_loop_eigenvalues"])
    assert eig.shape == (18, 2) and eig[:, 0].max() < -1.0
    assert tiltsitl(["analyze", "margins", "--controller", "geometric-int"]) == 2     # an integrator: refused
    assert "has internal state" in capsys.readouterr().err


SLOW = '''
import time
from autopilot.control import control_law
from autopilot.control.hover_hold import HoverHold


@control_law("slow", "hover-hold that takes 2 ms a call", full_actuation=True,
             build=lambda cls, ctx, **o: cls(ctx.airframe, ctx.allocator.rank))
class Slow(HoverHold):
    def update(self, state, sp):
        t_end = time.thread_time() + 0.002           # a slow law: 2 ms of CPU per call
        while time.thread_time() < t_end:
            pass
        return super().update(state, sp)
'''


def test_a_law_slower_than_its_budget_is_counted_and_fails_the_check(tmp_path, tiltarm, capsys):
    """The SITL's exit-line counter (``LawBudget``, a quarter of the 250 Hz period: 1 ms) counts
    every call of a 2 ms law; ``controller check`` fails its time."""
    from autopilot.core import FlightCore
    from autopilot.mavlink.shell import LawBudget
    from sim.world import WorldConfig

    path = tmp_path / "slow.py"
    path.write_text(SLOW)
    core = FlightCore(tiltarm, f"{path}:Slow", 250.0, "hover-attitude", feedback="estimator")
    core.clock = budget = LawBudget(0.25 / 250.0)
    world = WorldConfig(airborne=True, start=(0.0, 0.0, -2.5)).build()
    for k in range(60):                                   # 0.24 s: the estimator's 0.1 s, then control
        m = world.measure()
        o = m.imu
        out = core.step_arrays(m.t_us, o[3:6], o[6:9], o[9:12], float(o[12]),
                               *(m.position if m.position is not None else (None, None)))
        world.fly(list(out.throttle_pct) + list(out.servo_cmd_rad), out.armed)
    assert budget.calls == core.ticks > 20 and budget.over == budget.calls and budget.worst_ns > 2e6
    assert budget.summary() == (f"the law took more than its 1000 us budget on {budget.calls} of {budget.calls} "
                                f"control ticks (longest {budget.worst_ns / 1000:.0f} us)")
    from autopilot.control import load_law
    from sim.lawcheck import check_law

    rep = check_law(load_law(f"{path}:Slow"), tiltarm, n_random=100)     # 100 states: 0.2 s of a slow law
    checks = {c.name: c for c in rep.checks}
    assert not rep.ok and not checks["time"].ok and all(c.ok for n, c in checks.items() if n != "time")
    assert rep.call_us_median > 2000.0 and "of the 250 Hz loop's 4000 us (at most 25 %)" in checks["time"].detail
