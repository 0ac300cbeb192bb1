"""The thesis-style flight figure (position and error, attitude and error, throttle and tilts), and
what every figure of the project shares (``sim/campaign/plots.py``, ``sim/cli/analyze.py``): at
least three labelled ticks on every axis, no text under 8 pt, titles wrapped to the figure's
width, the actuator faults marked at their time."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from autopilot.rotation import quat_to_rot, rot_to_euler
from sim.inprocess.metrics import errors
from sim.model import tilts

MIN_TICKS = 3        #: labelled ticks on every axis of every figure
SMALL_PT = 8.0       #: the smallest text of any figure (legends, tick labels of crowded grids)
FLIGHT_DPI = 150
#: the smallest span of each axis of the flight figure (its unit): a hover's round-off (1e-14 m)
#: is drawn as the flat line it is, not blown up to fill the axis under a "1e-14" offset
FLIGHT_SPANS = {"ne": 0.1, "d": 0.1, "rp": 2.0, "yaw": 2.0, "perr": 0.01, "aerr": 1.0, "thr": 5.0,
                "omega": 20.0, "tilt": 2.0}
TRACK_SPAN_M = 0.1


def pyplot():
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def readable_ticks(ax) -> None:
    """At least :data:`MIN_TICKS` labelled ticks on both axes of ``ax``, the values on the labels
    (no offset text; a log axis over less than two decades labels 1, 2 and 5 of each decade, as
    plain numbers). Categorical axes (bar labels: a fixed or a category locator) keep theirs."""
    from matplotlib.category import StrCategoryLocator
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, MaxNLocator, ScalarFormatter

    for axis, limits in ((ax.xaxis, ax.get_xlim), (ax.yaxis, ax.get_ylim)):
        if isinstance(axis.get_major_locator(), (FixedLocator, StrCategoryLocator)):
            continue
        if axis.get_scale() == "log":
            lo, hi = sorted(limits())
            if lo > 0 and math.log10(hi / lo) < 2.0:
                axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
                axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            continue
        axis.set_major_locator(MaxNLocator(nbins="auto", steps=[1, 2, 2.5, 5, 10], min_n_ticks=MIN_TICKS))
        formatter = ScalarFormatter(useOffset=False)
        formatter.set_powerlimits((-4, 5))
        axis.set_major_formatter(formatter)


def _min_span(ax, span: float) -> None:
    """Widen the y limits of ``ax`` to at least ``span`` about their centre."""
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)


def wrap_to(text: str, width_in: float, fontsize_pt: float) -> str:
    """``text`` broken into lines that fit ``width_in`` inches at ``fontsize_pt`` (an average
    character is taken as 0.62 em, wider than DejaVu Sans' lower case)."""
    chars = max(12, int(width_in * 72.0 / (0.62 * fontsize_pt)))
    return "\n".join(textwrap.fill(line, chars) for line in text.split("\n"))


def mark_faults(ax, marks) -> None:
    """A dotted vertical line at each (time s, label) of ``marks`` on the time axis of ``ax``, its
    label written up along it (inside the axes: left of the line, right of it near the left edge)."""
    lo, hi = ax.get_xlim()
    for t, label in dict.fromkeys(marks):
        ax.axvline(t, color="0.2", linestyle=(0, (2, 2)), linewidth=1.2, zorder=4)
        left_edge = (t - lo) < 0.08 * (hi - lo)
        ax.text(t, 0.97, f" {label} ", transform=ax.get_xaxis_transform(), rotation=90, fontsize=SMALL_PT,
                ha="left" if left_edge else "right", va="top", color="0.2", zorder=5,
                bbox={"facecolor": "white", "alpha": 0.7, "edgecolor": "none", "pad": 1.0})


def save_figure(fig, path: str | Path, dpi: float) -> None:
    """``fig`` written to ``path`` (its suffix names the format) atomically
    (``params.files.atomic_write``): an old figure stays whole until the new one is."""
    from params.files import atomic_write

    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi), binary=True)


def plot_flight(log, path: str | Path, title: str) -> None:
    """Write the thesis-style figure of the flight to ``path`` (PNG, 150 dpi, no display needed):
    north/east and down on their own axes (the altitude does not squash the horizontal motion),
    roll/pitch apart from yaw, the errors, throttle, rotor speeds, tilts and the ground track.
    Setpoints are dashed and drawn over the measured lines; each actuator fault of the flight
    (``FlightLog.faults``) is a labelled vertical line at its time, and a cross on the track."""
    plt = pyplot()
    fig, ax = plt.subplot_mosaic([["ne", "d"], ["rp", "yaw"], ["perr", "aerr"], ["thr", "omega"], ["tilt", "track"]],
                                 figsize=(12, 13))
    t = log.t_ctrl
    pos = _draw_flight(ax, log)
    for key, a in ax.items():
        a.grid(True, alpha=0.3)
        if key != "track":
            a.set_xlabel("time (s)")
            a.set_xlim(t[0], t[-1])
            _min_span(a, FLIGHT_SPANS[key])
    lim = ax["track"].dataLim                 # the equal aspect adjusts the limits: widen the data's box
    if np.all(np.isfinite(lim.get_points())):
        ax["track"].update_datalim([lim.p0 - 0.5 * TRACK_SPAN_M, lim.p1 + 0.5 * TRACK_SPAN_M])
        ax["track"].autoscale_view()
    marks = [(float(ft), fault.describe()) for ft, fault, _ in log.faults]
    for key, a in ax.items():
        if key != "track":
            mark_faults(a, marks)
    at = [int(np.searchsorted(t, ft)) for ft, _ in marks]
    at = [k for k in at if k < len(t)]
    if at:
        ax["track"].plot(pos[at, 1], pos[at, 0], "x", color="0.2", markersize=9, markeredgewidth=2, zorder=5,
                         label="fault")
    for a in ax.values():
        a.legend(fontsize=SMALL_PT, loc="best", framealpha=0.6)
        readable_ticks(a)
    fig.suptitle(wrap_to(title, 11.5, 12.0), fontsize=12)
    fig.tight_layout()
    save_figure(fig, path, FLIGHT_DPI)
    plt.close(fig)


def _draw_flight(ax, log) -> np.ndarray:
    """The flight's lines on the mosaic ``ax``; returns the positions (NED, m) at the control ticks."""
    p = log.params
    xs = log.x[log.control_indices()]
    t = log.t_ctrl
    pos = xs[:, 0:3]
    sp = log.setpoint_position
    eul = np.degrees(np.array([rot_to_euler(quat_to_rot(x[6:10])) for x in xs]))
    eul_d = np.degrees(np.array([rot_to_euler(r) for r in log.setpoint_rotation]))
    att_err = errors(pos, xs[:, 6:10], sp, log.setpoint_rotation)[1]
    tilt_deg = np.degrees(tilts(p, xs))
    speed = xs[:, p.rotor_offset:p.rotor_offset + p.n_rotors]
    solid = {"linewidth": 1.6, "alpha": 0.75, "zorder": 2}
    dashed = {"linestyle": (0, (4, 2)), "linewidth": 1.1, "color": "k", "zorder": 3}

    def measured_and_setpoint(a, ys, yds, names, ylabel):
        for k, (y, yd, name) in enumerate(zip(ys, yds, names)):
            a.plot(t, y, color=f"C{k}", label=name, **solid)
            a.plot(t, yd, **dict(dashed, color=f"C{k}"), label=f"{name} setpoint")
        a.set_ylabel(ylabel)
    measured_and_setpoint(ax["ne"], pos.T[:2], sp.T[:2], ("n", "e"), "north, east (m)")
    measured_and_setpoint(ax["d"], [pos[:, 2]], [sp[:, 2]], ("d",), "down (m)")
    measured_and_setpoint(ax["rp"], eul.T[:2], eul_d.T[:2], ("roll", "pitch"), "roll, pitch (deg)")
    measured_and_setpoint(ax["yaw"], [eul[:, 2]], [eul_d[:, 2]], ("yaw",), "yaw (deg)")
    for k, name in enumerate("ned"):
        ax["perr"].plot(t, pos[:, k] - sp[:, k], color=f"C{k}", label=f"{name} - {name}_d")
    ax["perr"].set_ylabel("position error (m)")
    ax["aerr"].plot(t, att_err, color="C3", label="angle of R_d^T R")
    ax["aerr"].set_ylabel("attitude error (deg)")
    names = [r.name for r in p.airframe.rotors]
    for i, n in enumerate(names):
        ax["thr"].plot(t, log.throttle_pct[:, i], label=n)
        ax["omega"].plot(t, speed[:, i], label=n)
    ax["thr"].set_ylabel("throttle (%)")
    ax["omega"].set_ylabel("rotor speed (rad/s)")
    for j, i in enumerate(p.airframe.tilting_rotors):
        ax["tilt"].plot(t, tilt_deg[:, j], label=names[i])
    ax["tilt"].set_ylabel("tilt (deg)")
    ax["track"].plot(pos[:, 1], pos[:, 0], color="C0", label="path", **solid)
    ax["track"].plot(sp[:, 1], sp[:, 0], **dict(dashed, color="C0"), label="setpoint")
    ax["track"].set_xlabel("east (m)")
    ax["track"].set_ylabel("north (m)")
    ax["track"].set_aspect("equal", adjustable="datalim")
    return pos
