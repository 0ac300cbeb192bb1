"""A campaign's figures (PNG, matplotlib without a display), as the thesis' chapter 4 shows them:

- ``envelope[_delayD].png``: per law (rows) and set (columns), the position error (m) and the
  attitude error (deg) of every flight of the group overlaid against time, with the group's
  stable count (of the flights flown) in the title (thesis Figures 4.16-4.30: the twenty runs of a set together); a
  set with actuator faults has each fault's time marked (a labelled vertical line);
- ``success.png``: the fraction of stable flights per group, of the flights flown.

Both are at least 12 in wide at 100 dpi (1200 px), no text under 8 pt (``sim.inprocess.plot``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from params.campaign import FAULTS
from params.faults import parse_fault
from sim.inprocess.plot import SMALL_PT, mark_faults, pyplot, readable_ticks, save_figure, wrap_to

MAX_COLUMNS = 10     #: sets per envelope figure (a grid with more values is cut, the summary has all)
DPI = 100
MIN_WIDTH_IN = 12.0  #: every campaign figure: 1200 px at DPI
COLUMN_IN = 3.6      #: an envelope column
ROW_IN = 2.5         #: an envelope row (a law has two: position and attitude error)
LABEL_PT = 9.0
#: the smallest span of the envelopes' error axes (m, deg): a flight without error is a flat line at 0
POS_SPAN_M, ATT_SPAN_DEG = 0.01, 1.0


def _fault_marks(plans) -> list[tuple[float, str]]:
    """(time s, what) of every actuator fault of ``plans``, once each."""
    return list(dict.fromkeys((f.t_s, f.describe()) for p in plans
                              for f in (parse_fault(text) for text in p.params.get(FAULTS, ()))))


def plot_envelopes(rd, plans, summary: dict) -> list[Path]:
    """One envelope figure per delay; returns the files written."""
    plt = pyplot()
    written = []
    delays = sorted({p.coords["delay_samples"] for p in plans})
    stable = {(g["law"], g["set"], g["delay_samples"]): (g["stable"], g.get("flown", g["n"]))
              for g in summary["groups"]}
    for delay in delays:
        mine = [p for p in plans if p.coords["delay_samples"] == delay]
        laws = list(dict.fromkeys(p.coords["law"] for p in mine))
        sets = list(dict.fromkeys(p.coords["set"] for p in mine))[:MAX_COLUMNS]
        width = max(MIN_WIDTH_IN, COLUMN_IN * len(sets) + 1.2)
        fig, axes = plt.subplots(2 * len(laws), len(sets), figsize=(width, ROW_IN * 2 * len(laws) + 0.8),
                                 squeeze=False, sharex=True)
        for i, law in enumerate(laws):
            for j, name in enumerate(sets):
                group = [p for p in mine if p.coords["law"] == law and p.coords["set"] == name]
                _draw_group(rd, group, axes[2 * i, j], axes[2 * i + 1, j])
                k, n = stable.get((law, name, delay), (0, 0))
                axes[2 * i, j].set_title(wrap_to(f"{law} · {name}: {k}/{n} stable", width / len(sets), LABEL_PT),
                                         fontsize=LABEL_PT)
                if j == 0:
                    axes[2 * i, j].set_ylabel("pos. err. (m)", fontsize=LABEL_PT)
                    axes[2 * i + 1, j].set_ylabel("att. err. (deg)", fontsize=LABEL_PT)
                if i == len(laws) - 1:
                    axes[2 * i + 1, j].set_xlabel("t (s)", fontsize=LABEL_PT)
        fig.suptitle(wrap_to(f"campaign {summary['campaign']}: error envelopes, extra delay {delay} samples",
                             width - 0.5, 12.0), fontsize=12)
        fig.tight_layout()
        path = rd.dir / (f"envelope_delay{delay}.png" if len(delays) > 1 else "envelope.png")
        save_figure(fig, path, DPI)
        plt.close(fig)
        written.append(path)
    return written


def _draw_group(rd, group, ax_p, ax_a) -> None:
    """The error traces of one law x set (position on ``ax_p``, attitude on ``ax_a``), its faults marked."""
    for p in group:
        tr = rd.trace(p.id)
        if tr is None:
            continue
        ax_p.plot(tr["t"], np.minimum(tr["pos_err"], 10.0), lw=0.7, alpha=0.7)
        ax_a.plot(tr["t"], np.minimum(tr["att_err"], 180.0), lw=0.7, alpha=0.7)
    for ax, span in ((ax_p, POS_SPAN_M), (ax_a, ATT_SPAN_DEG)):
        ax.grid(alpha=0.3)
        ax.set_ylim(0.0, max(ax.get_ylim()[1], span))
        ax.tick_params(labelsize=SMALL_PT)
        readable_ticks(ax)
        mark_faults(ax, _fault_marks(group))


def plot_success(rd, summary: dict) -> Path:
    plt = pyplot()
    gs = summary["groups"]
    labels = [f"{g['law']}\n{g['set']}" + (f"\nd={g['delay_samples']}" if g["delay_samples"] else "") for g in gs]
    flown = [g.get("flown", g["n"]) for g in gs]                # of the flights flown (an interrupted run)
    rates = [g["stable"] / f if f else 0.0 for g, f in zip(gs, flown)]
    longest = max((len(line) for label in labels for line in label.split("\n")), default=1)
    width = max(MIN_WIDTH_IN, 0.45 * len(gs) + 2)
    fig, ax = plt.subplots(figsize=(width, 3.4 + longest * 0.62 * SMALL_PT / 72.0))
    ax.bar(range(len(gs)), rates, color=["tab:green" if r == 1.0 else "tab:orange" if r > 0 else "tab:red"
                                         for r in rates])
    for x, (g, f, r) in enumerate(zip(gs, flown, rates)):          # the counts: a bar of 0 is no bar
        ax.text(x, r + 0.01, f"{g['stable']}/{f}", ha="center", va="bottom", fontsize=SMALL_PT)
    ax.set_xticks(range(len(gs)), labels, fontsize=SMALL_PT, rotation=90)
    ax.set_ylim(0, 1.12)
    ax.set_ylabel("stable fraction")
    readable_ticks(ax)
    ax.set_title(wrap_to(f"campaign {summary['campaign']}: success rates", width - 0.5, 12.0))
    fig.tight_layout()
    path = rd.dir / "success.png"
    save_figure(fig, path, DPI)
    plt.close(fig)
    return path


def plot_campaign(rd, spec, plans, summary: dict) -> list[Path]:
    """Every figure of the campaign into its directory."""
    return plot_envelopes(rd, plans, summary) + [plot_success(rd, summary)]
