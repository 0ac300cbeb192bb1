"""Every figure the project draws, from small inputs, read as a user reads it (issue 28): its size in
pixels, no text outside the canvas (the tight bounding box and every drawn text's extent inside
it), at least three labelled ticks on every axis and the values on the labels (no offset text), no
text under 8 pt at the saved dpi, and a flight's actuator faults marked at their time; the replays'
recordings open with the 3D eye on the path.

The figure kinds (every ``savefig`` of sim/ and gcs/): the flight figure (``tiltsitl fly --plot``,
``tiltsitl campaign replay --plot``: ``sim.inprocess.plot.plot_flight``), a campaign's
``envelope.png`` and ``success.png`` (``sim.campaign.plots``), and the four ``tiltsitl analyze
... --plot`` figures (``sim.cli.analyze``)."""

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

MIN_PT = 8.0
MIN_TICKS = 3
#: the smallest width (px) of each kind of figure
MIN_WIDTH_PX = {"flight": 1200, "envelope": 1200, "success": 1200, "plant": 1200, "mu": 1000,
                "sensitivity": 1200, "skewed": 1000}
FAULT = "motor 1 loss 30%"


def _drawn_tick_labels(axis):
    """The tick labels ``axis`` draws: visible, not empty, at a tick inside the view interval."""
    lo, hi = sorted(axis.get_view_interval())
    tol = 1e-9 * max(abs(lo), abs(hi), 1e-300)
    locs = axis.get_majorticklocs()
    return [tick.label1 for loc, tick in zip(locs, axis.get_major_ticks(len(locs)))
            if lo - tol <= loc <= hi + tol and tick.label1.get_visible() and tick.label1.get_text().strip()]


def _tick_problems(fig) -> list[str]:
    """Each axis with fewer than MIN_TICKS labels (unless it hides them for an axis it shares,
    which shows them), and each axis with an offset or multiplier text beside its labels."""
    bad = []
    for ax in fig.axes:
        for name, axis, shared in (("x", ax.xaxis, ax.get_shared_x_axes()), ("y", ax.yaxis, ax.get_shared_y_axes())):
            n = len(_drawn_tick_labels(axis))
            hidden = not any(t.label1.get_visible() for t in axis.get_major_ticks())
            siblings = [getattr(a, f"{name}axis") for a in shared.get_siblings(ax) if a is not ax]
            if n < MIN_TICKS and not (hidden and any(len(_drawn_tick_labels(s)) >= MIN_TICKS for s in siblings)):
                bad.append(f"{ax.get_title() or ax.get_ylabel()!r}: {n} labelled {name} ticks")
            if axis.get_offset_text().get_text().strip():
                bad.append(f"{ax.get_title() or ax.get_ylabel()!r}: {name} offset {axis.get_offset_text().get_text()}")
    return bad


def _text_problems(fig, renderer) -> list[str]:
    """Each drawn text that leaves the canvas or is smaller than MIN_PT."""
    from matplotlib.text import Text

    ticks = {id(t.label1) for ax in fig.axes for axis in (ax.xaxis, ax.yaxis) for t in axis.get_major_ticks()}
    drawn = [t for ax in fig.axes for axis in (ax.xaxis, ax.yaxis) for t in _drawn_tick_labels(axis)]
    drawn += [t for t in fig.findobj(Text) if id(t) not in ticks and t.get_visible() and t.get_text().strip()]
    bad = []
    for t in drawn:
        e = t.get_window_extent(renderer)
        if e.x0 < -1 or e.y0 < -1 or e.x1 > fig.bbox.width + 1 or e.y1 > fig.bbox.height + 1:
            bad.append(f"{t.get_text()!r} at {e.bounds} outside {fig.bbox.bounds}")
        if t.get_fontsize() < MIN_PT:
            bad.append(f"{t.get_text()!r}: {t.get_fontsize()} pt")
    return bad


def _read(fig, path: Path, dpi: float) -> dict:
    """What a user sees of ``fig`` as saved to ``path`` at ``dpi``."""
    import matplotlib.image as mpimg

    fig.set_dpi(dpi)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    tight, canvas = fig.get_tightbbox(renderer), fig.bbox_inches
    problems = _text_problems(fig, renderer) + _tick_problems(fig)
    if not (tight.x0 >= -0.01 and tight.y0 >= -0.01 and tight.x1 <= canvas.x1 + 0.01 and tight.y1 <= canvas.y1 + 0.01):
        problems.append(f"tight bounding box {tight.bounds} (in) outside the canvas {canvas.bounds}")
    height, width = mpimg.imread(path).shape[:2]
    marks = [(ax, [ln.get_xdata()[0] for ln in ax.get_lines() if len(set(ln.get_xdata())) == 1
                   and len(ln.get_xdata()) == 2], [t.get_text() for t in ax.texts]) for ax in fig.axes]
    return {"path": path, "px": (width, height), "problems": problems, "marks": marks}


@pytest.fixture
def saved(monkeypatch):
    """Every figure saved while the test runs, read as it is saved (``_read``)."""
    from matplotlib.figure import Figure

    seen: list[dict] = []
    real = Figure.savefig

    def savefig(fig, fname, *args, **kwargs):
        real(fig, fname, *args, **kwargs)
        if hasattr(fname, "flush"):              # params.files.atomic_write's temporary file, beside the
            fname.flush()                        # figure's: .NAME.XXXX.tmp until it is renamed to NAME
            tmp = Path(fname.name)
            read = _read(fig, tmp, kwargs.get("dpi", fig.dpi))
            read["path"] = tmp.with_name(tmp.name[1:].rsplit(".", 2)[0])
        else:
            read = _read(fig, Path(fname), kwargs.get("dpi", fig.dpi))
        seen.append(read)
    monkeypatch.setattr(Figure, "savefig", savefig)
    return seen


def _readable(fig: dict, kind: str) -> None:
    assert fig["px"][0] >= MIN_WIDTH_PX[kind], (fig["path"].name, fig["px"])
    assert not fig["problems"], (fig["path"].name, fig["problems"])


def _faults_marked(fig: dict, t_s: float, label: str, axes: int) -> None:
    """``axes`` axes of the figure have a vertical line at ``t_s`` with ``label`` beside it."""
    marked = [ax for ax, lines, texts in fig["marks"]
              if any(abs(x - t_s) < 1e-9 for x in lines) and any(label in t for t in texts)]
    assert len(marked) >= axes, (fig["path"].name, len(marked), axes)


def test_the_flight_figure_is_readable_and_marks_its_fault(tmp_path, saved, capsys):
    """A hover (its north, east, roll, pitch, yaw and tilts flat to round-off: 1e-14 m) and the same
    hover with a motor fault at 5 s."""
    from sim.cli.main import main

    assert main(["fly", "hover", "--plot", str(tmp_path / "hover.png")]) == 0
    assert main(["fly", "hover", "--fault", "motor 1 loss 0.3 at 5", "--plot", str(tmp_path / "fault.png")]) == 0
    assert capsys.readouterr().out.count("wrote ") == 2
    hover, fault = saved
    for fig in (hover, fault):
        _readable(fig, "flight")
    assert not any(lines for _, lines, _ in hover["marks"])
    _faults_marked(fault, 5.0, FAULT, axes=9)            # every time axis; the track has a cross


@pytest.fixture(scope="module")
def tiny_campaign(tmp_path_factory):
    """Three flights of 2 s of the faults-hover campaign, their faults moved to 1 s: (its
    directory, plans, summary), figures not drawn."""
    from params.campaign import FAULTS, load_campaign
    from sim.campaign.plan import expand
    from sim.campaign.runner import run_campaign

    spec = load_campaign("faults-hover")
    plans = [p for p in expand(spec, deep=False) if p.law == "geometric" and p.coords["fault_aware"] == 1.0][:3]
    plans = [p._replace(duration_s=2.0, params={**p.params, FAULTS: tuple(f.replace(" at 10", " at 1")
                                                                          for f in p.params[FAULTS])})
             for p in plans]
    assert [p.params[FAULTS] for p in plans] == [(), ("motor 1 loss 30% at 1",), ("motor 1 off at 1",)]
    out = tmp_path_factory.mktemp("campaign")
    res = run_campaign(spec, plans, {"defining": {"tiny": 1}}, out, "serial", progress=False, plots=False)
    return out, plans, res.summary


def test_the_campaign_figures_are_readable_and_mark_the_faults(tiny_campaign, saved):
    from sim.campaign.plots import plot_campaign, plot_envelopes
    from sim.campaign.results import ResultsDir

    out, plans, summary = tiny_campaign
    rd = ResultsDir(out, {"defining": {"tiny": 1}}, resume=True)
    try:
        written = plot_campaign(rd, None, plans, summary)
        one_set = plot_envelopes(rd, plans[1:2], summary)        # a single column: the narrowest envelope
    finally:
        rd.close()
    assert [p.name for p in written + one_set] == ["envelope.png", "success.png", "envelope.png"]
    envelope, success, narrow = saved
    for fig, kind in ((envelope, "envelope"), (success, "success"), (narrow, "envelope")):
        _readable(fig, kind)
    _faults_marked(envelope, 1.0, FAULT, axes=2)         # its set's position and attitude axes
    _faults_marked(envelope, 1.0, "motor 1 off", axes=2)
    _faults_marked(narrow, 1.0, FAULT, axes=2)


def test_the_analysis_figures_are_readable(tmp_path, saved, capsys):
    from sim.cli.analyze import plot_mu, plot_plant_set, plot_sensitivity, plot_skewed

    rng = np.random.default_rng(3)
    nominal = np.diag([6e2, 1.5e3, 1.2e3, 1e2])
    nominal[3, 1] = 2e-12                                         # a coupling of round-off size
    samples = [nominal * (1 + 0.1 * rng.uniform(-1, 1, (4, 4))) + 1e-3 * rng.uniform(0, 1, (4, 4))
               for _ in range(5)]
    plot_plant_set(nominal, samples, 0.1, tmp_path / "plant.png")
    # a sweep over 1-10 rad/s (and w = 0): under two decades on the log axis
    sweep = SimpleNamespace(freqs=np.array([0.0, 1.0, 2.0, 5.0, 10.0]), upper=np.array([0.3, 0.32, 0.38, 0.35, 0.2]),
                            lower=np.array([0.0, 0.3, 0.37, 0.3, 0.1]), destabilizing=SimpleNamespace(k=2.7),
                            peak_upper=0.38, k_certified=1 / 0.38)
    plot_mu(sweep, {"airframe": "tandem"}, tmp_path / "mu.png")
    names = ["I_xx", "I_yy", "I_zz", "m", "k_fs", "l_s", "w_eq2", "w_eq4", "k_ds", "k_fb", "l_b", "l_sh", "k_db"]
    plot_sensitivity(names, rng.uniform(0, 9, 13), rng.uniform(0, 1.3, 13), 0.5, tmp_path / "sensitivity.png")
    rows = [{"model": i + 1, "k_stable": 2.4 + i / 2, "k_unstable": None if i == 2 else 2.6 + i / 2,
             "paper_k": 2.9 + i / 2} for i in range(6)]
    plot_skewed(rows, tmp_path / "skewed.png")
    assert capsys.readouterr().out.count("wrote ") == 4
    for fig, kind in zip(saved, ("plant", "mu", "sensitivity", "skewed")):
        assert fig["path"].stem == kind
        _readable(fig, kind)


# -- the recordings ------------------------------------------------------------------------------

def _eye(path):
    """(eye position, look target) of the 3D view in the recording's blueprint."""
    from rerun.chunk import RrdReader

    blueprints = RrdReader(path).blueprints()
    assert len(blueprints) == 1, f"{path}: {len(blueprints)} blueprints"
    for chunk in RrdReader(path).stream(store=blueprints[0]):
        rb = chunk.to_record_batch()
        if chunk.entity_path.endswith("/EyeControls3D"):
            return (np.array(rb.column("EyeControls3D:position").to_pylist()[0][0]),
                    np.array(rb.column("EyeControls3D:look_target").to_pylist()[0][0]))
    raise AssertionError(f"{path}: no 3D eye in its blueprint")


def _in_view(path, points) -> None:
    """The eye looks at the centre of ``points`` and sees every one within 25 deg of its line of
    sight (Rerun's 3D eye: 55 deg of vertical field of view)."""
    pos, target = _eye(path)
    lo, hi = points.min(axis=0), points.max(axis=0)
    np.testing.assert_allclose(target, 0.5 * (lo + hi), atol=1e-4)
    sight = (target - pos) / np.linalg.norm(target - pos)
    rays = (points - pos) / np.linalg.norm(points - pos, axis=1)[:, None]
    assert math.degrees(math.acos(float(np.clip(rays @ sight, -1, 1).min()))) < 25.0


def _eight(n: int, centre) -> np.ndarray:
    s = np.linspace(0.0, 2 * np.pi, n)
    return np.asarray(centre) + np.column_stack([6 * np.sin(s), 3 * np.sin(2 * s), 0.5 * np.sin(s)])


def test_a_flight_log_replay_opens_with_the_path_in_view(tmp_path):
    from gcs.replay import flight_to_rrd

    n = 300
    pos = _eight(n, (40.0, -25.0, -30.0))                       # far from the origin, where the vehicle took off
    log = {"t": np.arange(n) * 0.01, "position": pos, "setpoint_position": pos + 0.05,
           "quaternion": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), "airframe": np.array("tiltarm"),
           "rotor_names": np.array(["m1", "m2", "m3", "m4"]), "tilt_names": np.array(["m1", "m2", "m3", "m4"]),
           "rotor_speed": np.full((n, 4), 435.0), "throttle_pct": np.full((n, 4), 58.8), "tilt": np.zeros((n, 4))}
    flight_to_rrd(log, tmp_path / "flight.rrd")
    _in_view(tmp_path / "flight.rrd", np.concatenate([pos, pos + 0.05]))


def test_a_tlog_replay_opens_with_the_path_in_view(tmp_path, capsys):
    from pymavlink.dialects.v20 import common as mavlink

    from autopilot.mavlink.tlog import TlogWriter
    from gcs.cli import main as gcs_main

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    tlog = TlogWriter(str(tmp_path / "gcs.tlog"))
    pos = _eight(200, (40.0, -25.0, -30.0))
    for k, (n, e, d) in enumerate(pos):
        ms = 20 * k
        if k % 50 == 0:
            tlog.write(ms * 1000, mav.heartbeat_encode(2, 12, 129, 0, 4).pack(mav))   # quadrotor, PX4, armed
        tlog.write(ms * 1000, mav.local_position_ned_encode(ms, n, e, d, 0, 0, 0).pack(mav))
        tlog.write(ms * 1000, mav.attitude_quaternion_encode(ms, 1, 0, 0, 0, 0, 0, 0).pack(mav))
    tlog.close()
    assert gcs_main(["replay", str(tmp_path / "gcs.tlog"), "-o", str(tmp_path / "t.rrd")]) == 0
    assert "messages of system 1" in capsys.readouterr().out
    _in_view(tmp_path / "t.rrd", pos.astype(np.float32).astype(float))
