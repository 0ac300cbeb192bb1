"""A campaign's figures (PNG, matplotlib without a display), as the thesis' chapter 4 shows them:

- ``envelope[_delayD].png``: per law (rows) and set (columns), the position error (m) and the
  attitude error (deg) of every flight of the group overlaid against time, with the group's
  stable count in the title (thesis Figures 4.16-4.30: the twenty runs of a set together);
- ``success.png``: the fraction of stable flights per group.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MAX_COLUMNS = 10     #: sets per envelope figure (a grid with more values is cut, the summary has all)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_envelopes(rd, plans, summary: dict) -> list[Path]:
    """One envelope figure per delay; returns the files written."""
    plt = _pyplot()
    written = []
    delays = sorted({p.coords["delay_samples"] for p in plans})
    stable = {(g["law"], g["set"], g["delay_samples"]): (g["stable"], g["n"]) for g in summary["groups"]}
    for delay in delays:
        mine = [p for p in plans if p.coords["delay_samples"] == delay]
        laws = list(dict.fromkeys(p.coords["law"] for p in mine))
        sets = list(dict.fromkeys(p.coords["set"] for p in mine))[:MAX_COLUMNS]
        fig, axes = plt.subplots(2 * len(laws), len(sets), figsize=(3.2 * len(sets) + 1, 2.4 * 2 * len(laws)),
                                 squeeze=False, sharex=True)
        for i, law in enumerate(laws):
            for j, name in enumerate(sets):
                ax_p, ax_a = axes[2 * i, j], axes[2 * i + 1, j]
                for p in mine:
                    if p.coords["law"] != law or p.coords["set"] != name:
                        continue
                    tr = rd.trace(p.id)
                    if tr is None:
                        continue
                    ax_p.plot(tr["t"], np.minimum(tr["pos_err"], 10.0), lw=0.6, alpha=0.7)
                    ax_a.plot(tr["t"], np.minimum(tr["att_err"], 180.0), lw=0.6, alpha=0.7)
                k, n = stable.get((law, name, delay), (0, 0))
                ax_p.set_title(f"{law} · {name}: {k}/{n} stable", fontsize=8)
                ax_p.grid(alpha=0.3)
                ax_a.grid(alpha=0.3)
                if j == 0:
                    ax_p.set_ylabel("pos. err. (m)", fontsize=8)
                    ax_a.set_ylabel("att. err. (deg)", fontsize=8)
                if i == len(laws) - 1:
                    ax_a.set_xlabel("t (s)", fontsize=8)
        fig.suptitle(f"campaign {summary['campaign']}: error envelopes, extra delay {delay} samples")
        fig.tight_layout()
        path = rd.dir / (f"envelope_delay{delay}.png" if len(delays) > 1 else "envelope.png")
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written


def plot_success(rd, summary: dict) -> Path:
    plt = _pyplot()
    gs = summary["groups"]
    labels = [f"{g['law']}\n{g['set']}" + (f"\nd={g['delay_samples']}" if g["delay_samples"] else "") for g in gs]
    rates = [g["stable"] / g["n"] if g["n"] else 0.0 for g in gs]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(gs) + 2), 3.8))
    ax.bar(range(len(gs)), rates, color=["tab:green" if r == 1.0 else "tab:orange" if r > 0 else "tab:red"
                                         for r in rates])
    ax.set_xticks(range(len(gs)), labels, fontsize=6, rotation=90)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("stable fraction")
    ax.set_title(f"campaign {summary['campaign']}: success rates")
    fig.tight_layout()
    path = rd.dir / "success.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_campaign(rd, spec, plans, summary: dict) -> list[Path]:
    """Every figure of the campaign into its directory."""
    return plot_envelopes(rd, plans, summary) + [plot_success(rd, summary)]
