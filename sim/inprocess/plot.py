"""The thesis-style flight figure (position and error, attitude and error, throttle and tilts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from autopilot.rotation import quat_to_rot, rot_to_euler
from sim.inprocess.metrics import errors
from sim.model import tilts


def plot_flight(log, path: str | Path, title: str) -> None:
    """Write a 3x2 PNG figure of the flight to ``path`` (matplotlib, no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = log.params
    idx = log.control_indices()
    xs = log.x[idx]
    t = log.t_ctrl
    pos = xs[:, 0:3]
    sp = log.setpoint_position
    eul = np.degrees(np.array([rot_to_euler(quat_to_rot(x[6:10])) for x in xs]))
    eul_d = np.degrees(np.array([rot_to_euler(r) for r in log.setpoint_rotation]))
    att_err = errors(pos, xs[:, 6:10], sp, log.setpoint_rotation)[1]
    tilt_deg = np.degrees(tilts(p, xs))
    fig, ax = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    labels = ("n", "e", "d")
    for k in range(3):
        ax[0, 0].plot(t, pos[:, k], label=f"{labels[k]}")
        ax[0, 0].plot(t, sp[:, k], "--", color=f"C{k}", linewidth=0.8)
        ax[0, 1].plot(t, pos[:, k] - sp[:, k], label=f"{labels[k]} - {labels[k]}_d")
    ax[0, 0].set_ylabel("position (m), dashed: setpoint")
    ax[0, 1].set_ylabel("position error (m)")
    for k, name in enumerate(("roll", "pitch", "yaw")):
        ax[1, 0].plot(t, eul[:, k], label=name)
        ax[1, 0].plot(t, eul_d[:, k], "--", color=f"C{k}", linewidth=0.8)
    ax[1, 1].plot(t, att_err, label="angle of R_d^T R")
    ax[1, 0].set_ylabel("attitude (deg), dashed: setpoint")
    ax[1, 1].set_ylabel("attitude error (deg)")
    names = [r.name for r in p.airframe.rotors]
    for i, n in enumerate(names):
        ax[2, 0].plot(t, log.throttle_pct[:, i], label=n)
    ax[2, 0].set_ylabel("throttle (%)")
    for j, i in enumerate(p.airframe.tilting_rotors):
        ax[2, 1].plot(t, tilt_deg[:, j], label=names[i])
    ax[2, 1].set_ylabel("tilt (deg)")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    for a in ax[2]:
        a.set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
