"""``tiltsitl analyze trim``: the truth's steady forward flight across speeds (``sim.trim.flight_trim``),
as a table, JSON and a plot.

The maths is in ``sim.trim`` (pure); this module only sweeps, prints, writes and plots. A sweep
stops being a table where a trim no longer exists: the first such speed and why are printed
(and in the JSON's ``no_trim``), the sweep goes on past it (a trim may exist again at a higher
speed only by another mechanism, so the rest is reported too).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from params import load_airframe
from params.cli import add_json, airframe, choice, emit_json, number, output_file, vector3
from params.errors import BadInput

#: the most speeds one sweep solves
MAX_SPEEDS = 1000


def speed_range(text: str) -> list[float]:
    """Argument type: ``V`` or ``START:STOP:STEP`` (m/s, STOP included when the steps reach it)."""
    parts = text.split(":")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a speed or START:STOP:STEP: {text!r}") from None
    if not all(math.isfinite(v) for v in vals) or len(vals) not in (1, 3):
        raise argparse.ArgumentTypeError(f"not a speed or START:STOP:STEP: {text!r}")
    if len(vals) == 1:
        speeds = vals
    else:
        start, stop, step = vals
        if step <= 0.0 or stop < start:
            raise argparse.ArgumentTypeError(f"{text!r}: STEP must be positive and STOP at least START")
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > MAX_SPEEDS:
            raise argparse.ArgumentTypeError(f"{text!r}: {n} speeds, at most {MAX_SPEEDS}")
        speeds = [start + k * step for k in range(n)]
    if any(v < 0.0 or v > 100.0 for v in speeds):
        raise argparse.ArgumentTypeError(f"{text!r}: speeds must be in [0, 100] m/s")
    return [round(v, 9) for v in speeds]


def trim_sweep(p, speeds, heading_rad: float, climb: float, wind, attitude: str) -> tuple[list, list]:
    """(the trims, the speeds without one as (speed, why)), each speed started from the last trim."""
    from sim.trim import TrimError, flight_trim

    trims, missing, last = [], [], None
    for v in speeds:
        try:
            last = flight_trim(p, v, heading_rad, climb, wind, attitude, start=last)
            trims.append(last)
        except TrimError as exc:
            missing.append((v, str(exc)))
            last = None
    return trims, missing


def cmd_analyze_trim(args) -> int:
    from sim.model import pack_params

    af = load_airframe(args.airframe)
    p = pack_params(af)
    wind = args.wind or (0.0, 0.0, 0.0)
    trims, missing = trim_sweep(p, args.speed, math.radians(args.heading), args.climb, wind, args.attitude)
    names = [r.name for r in af.rotors]
    tilted = [af.rotors[i].name for i in af.tilting_rotors]
    print(f"steady flight of {af.name} (the truth{', with its aerodynamics' if af.aero_active else ', no aerodynamics'}),"
          f" heading {args.heading:g} deg, climb {args.climb:g} m/s, wind {tuple(wind)} m/s NED, attitude "
          f"policy {args.attitude}:")
    head = (f"  {'m/s':>6}{'roll':>8}{'pitch':>8}" + "".join(f"{'tilt ' + n[:9]:>16}" for n in tilted)
            + "".join(f"{'rad/s ' + n[:9]:>17}" for n in names) + f"{'shaft W':>10}  limits")
    print(head)
    rows = {t.speed_m_s: t for t in trims}
    for v in args.speed:
        t = rows.get(v)
        if t is None:
            print(f"  {v:>6.2f}  no trim")
            continue
        print(f"  {v:>6.2f}{math.degrees(t.roll_rad):>8.2f}{math.degrees(t.pitch_rad):>8.2f}"
              + "".join(f"{math.degrees(a):>16.2f}" for a in t.tilt_rad)
              + "".join(f"{om:>17.1f}" for om in t.rotor_speed_rad_s)
              + f"{t.shaft_power_w:>10.2f}  {', '.join(t.saturated) or '-'}")
    for v, why in missing[:1]:
        print(f"no trim from {v:g} m/s: {why}")
    if len(missing) > 1:
        print(f"no trim at {len(missing)} of the {len(args.speed)} speeds: "
              + ", ".join(f"{v:g}" for v, _ in missing))
    emit_json(args, {"airframe": af.name, "aero": af.aero_active, "attitude": args.attitude,
                     "heading_deg": args.heading, "climb_m_s": args.climb, "wind_ned_m_s": list(wind),
                     "trims": [t.as_dict(p) for t in trims],
                     "no_trim": [{"speed_m_s": v, "why": why} for v, why in missing]})
    if args.plot:
        plot_trims(af, trims, args.attitude, args.plot)
    return 0 if trims else 1


def plot_trims(af, trims, attitude: str, path) -> None:
    """Pitch and tilts, rotor speeds and shaft power against speed."""
    from sim.inprocess.plot import pyplot, readable_ticks, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    v = np.array([t.speed_m_s for t in trims])
    axes[0].plot(v, [math.degrees(t.pitch_rad) for t in trims], "-o", ms=3, label="pitch")
    axes[0].plot(v, [math.degrees(t.roll_rad) for t in trims], "-", lw=0.8, label="roll")
    for j, i in enumerate(af.tilting_rotors):
        axes[0].plot(v, [math.degrees(t.tilt_rad[j]) for t in trims], "--", label=f"tilt {af.rotors[i].name}")
    axes[0].set_ylabel("deg")
    for k, r in enumerate(af.rotors):
        axes[1].plot(v, [t.rotor_speed_rad_s[k] for t in trims], "-", label=r.name)
    axes[1].set_ylabel("rotor speed (rad/s)")
    axes[2].plot(v, [t.shaft_power_w for t in trims], "-o", ms=3)
    axes[2].set_ylabel("shaft power (W)")
    axes[2].set_xlabel("speed over the ground (m/s)")
    axes[0].set_title(f"{af.name}: steady flight, {attitude} policy")
    for ax in axes:
        ax.grid(True, lw=0.3)
        readable_ticks(ax)
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, 110)
    print(f"wrote {path}")


def register(an_sub) -> None:
    """``tiltsitl analyze trim``."""
    from sim.trim import ATTITUDES
    from sim.wind import MAX_WIND_M_S

    p = an_sub.add_parser("trim", help="the truth's steady forward flight across speeds (pitch, tilts, power)",
                          description="Solves the truth's steady straight flight (zero accelerations at constant "
                                      "velocity) at each speed: roll, pitch, tilts, rotor speeds, throttles, thrusts, "
                                      "the total shaft power (sum Kq Omega^3) and the actuators at a limit; says "
                                      "where no trim exists and why. Policies: pitch (the tilts held, the body "
                                      "pitches like a conventional multirotor) or level (the body level, the rotors "
                                      "tilt: the allocation's minimum-norm choice). The airframe's aerodynamics "
                                      "([aero] in its file) act; the wind is the air's velocity.")
    p.add_argument("--airframe", type=airframe, default="tiltarm", help="airframe name or file (default: tiltarm)")
    p.add_argument("--speed", type=speed_range, default=speed_range("0:12:1"), metavar="V|START:STOP:STEP",
                   help="speed over the ground, m/s (default 0:12:1)")
    p.add_argument("--climb", type=number(-20.0, 20.0), default=0.0, metavar="V", help="climb rate, m/s (default 0)")
    p.add_argument("--heading", type=number(-360.0, 360.0), default=0.0, metavar="DEG",
                   help="course over the ground and yaw, deg (default 0: north)")
    p.add_argument("--wind", type=vector3(MAX_WIND_M_S, "wind"), default=None, metavar="N,E,D",
                   help="the air's velocity, m/s NED (default 0,0,0)")
    p.add_argument("--attitude", type=choice(ATTITUDES, "attitude policy"), default="pitch",
                   help="pitch (default) or level")
    add_json(p, "the trims and the speeds without one")
    p.add_argument("--plot", type=output_file(".png"), metavar="FILE.png", help="also draw the sweep to FILE.png")
    p.set_defaults(func=cmd_analyze_trim)


__all__ = ["cmd_analyze_trim", "register", "speed_range", "trim_sweep"]
