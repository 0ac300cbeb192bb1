"""The thesis-style flight figure (position and error, attitude and error, throttle and tilts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from autopilot.rotation import quat_to_rot, rot_to_euler
from sim.inprocess.metrics import errors
from sim.model import tilts


def plot_flight(log, path: str | Path, title: str) -> None:
    """Write the thesis-style figure of the flight to ``path`` (PNG, 150 dpi, no display needed):
    north/east and down on their own axes (the altitude does not squash the horizontal motion),
    roll/pitch apart from yaw, the errors, throttle, rotor speeds, tilts and the ground track.
    Setpoints are dashed and drawn over the measured lines."""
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
    speed = xs[:, p.rotor_offset:p.rotor_offset + p.n_rotors]
    fig, ax = plt.subplot_mosaic([["ne", "d"], ["rp", "yaw"], ["perr", "aerr"], ["thr", "omega"], ["tilt", "track"]],
                                 figsize=(12, 13))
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
    for key, a in ax.items():
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best", framealpha=0.6)
        if key != "track":
            a.set_xlabel("time (s)")
            a.set_xlim(t[0], t[-1])
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
