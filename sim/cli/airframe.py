"""``tiltsitl airframe show | list``."""

from __future__ import annotations

import argparse
import math
from typing import Sequence

import numpy as np

from params import list_airframes, load_airframe
from params.cli import emit_json, json_mode


def _matrix_text(m: np.ndarray, row_names: Sequence[str], col_names: Sequence[str], fmt: str = "{:>11.5g}") -> str:
    width = max(len(n) for n in row_names)
    head = " " * (width + 1) + "".join(f"{c[:11]:>12}" for c in col_names)
    m = np.where(np.abs(m) < 1e-12, 0.0, m)  # print round-off as 0
    rows = [f"{n:<{width}} " + "".join(" " + fmt.format(v) for v in row) for n, row in zip(row_names, m)]
    return "\n".join([head] + rows)


def airframe_report(name: str) -> dict:
    """The ``airframe show`` figures as a JSON-ready dict (keys fixed by the CLI contract)."""
    from autopilot.allocation import Allocator

    af = load_airframe(name)
    al = Allocator(af)
    return {
        "name": af.name,
        "description": af.description,
        "source": af.source,
        "rotor_names": [r.name for r in af.rotors],
        "tilting_rotors": [af.rotors[i].name for i in af.tilting_rotors],
        "mass_kg": af.mass_kg,
        "inertia_kg_m2": np.asarray(af.inertia_kg_m2).tolist(),
        "hover": {
            "rotor_speed_rad_s": al.trim.rotor_speed_rad_s.tolist(),
            "throttle_pct": al.trim.throttle_pct.tolist(),
            "tilt_rad": al.trim.tilt_rad.tolist(),
        },
        "effectiveness": al.matrix.tolist(),
        "allocation": al.pinv.tolist(),
        "virtual_inputs": list(al.eff.inputs),
        "rank": al.rank,
        "condition": al.condition,
    }


def cmd_airframe_show(args: argparse.Namespace) -> int:
    rep = airframe_report(args.name)
    emit_json(args, rep)
    if json_mode(args):
        return 0
    print(f"airframe {rep['name']}  ({rep['source']})")
    print(f"  {rep['description']}")
    print(f"  mass {rep['mass_kg']:g} kg")
    print("  inertia (kg m^2):")
    for row in rep["inertia_kg_m2"]:
        print("    " + "  ".join(f"{v:10.5g}" for v in row))
    print("  hover trim:")
    for i, n in enumerate(rep["rotor_names"]):
        print(f"    {n:<12} {rep['hover']['rotor_speed_rad_s'][i]:9.3f} rad/s  "
              f"{rep['hover']['throttle_pct'][i]:7.3f} %")
    for j, n in enumerate(rep["tilting_rotors"]):
        print(f"    {n:<12} tilt {math.degrees(rep['hover']['tilt_rad'][j]):.3f} deg")
    cols = rep["virtual_inputs"]
    print("  effectiveness E (rows Fx Fy Fz L M N, body FRD, SI; wrench = E @ virtual):")
    print("    " + _matrix_text(np.array(rep["effectiveness"]), ["Fx", "Fy", "Fz", "L", "M", "N"],
                                cols).replace("\n", "\n    "))
    print("  allocation pinv(E):")
    print("    " + _matrix_text(np.array(rep["allocation"]), cols,
                                ["Fx", "Fy", "Fz", "L", "M", "N"]).replace("\n", "\n    "))
    print(f"  rank {rep['rank']} of 6, condition number {rep['condition']:.4g}")
    if rep["rank"] < 6:
        print("  under-actuated: some wrench directions cannot be produced")
    return 0


def cmd_airframe_list(args: argparse.Namespace) -> int:
    for name in list_airframes():
        print(f"{name:<10} {load_airframe(name).description}")
    return 0
