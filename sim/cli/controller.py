"""``tiltsitl controller new | check | list``: your own control law (``sim.lawcheck``,
``autopilot.control.registry``)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from params.cli import add_json, airframe, emit_json, json_mode
from params.errors import BadInput


def cmd_controller_new(args: argparse.Namespace) -> int:
    from sim.lawcheck import template

    name = args.name
    if not re.fullmatch(r"[a-z][a-z0-9_-]{0,31}", name):
        raise BadInput(f"law name {name!r}: 1-32 characters of lower case letters, digits, '-' or '_', starting "
                         "with a letter (it is the name the law declares)")
    folder = Path(args.dir)
    if not folder.is_dir():
        raise BadInput(f"--dir {folder}: no such directory")
    path = folder / (name.replace("-", "_") + ".py")
    if path.exists() and not args.force:
        raise BadInput(f"{path} exists (--force overwrites it)")
    cls, text = template(name, str(path))
    from params.files import atomic_write

    atomic_write(path, lambda fh: fh.write(text))
    spec = f"{path}:{cls}"
    print(f"wrote {path}: law {name!r}, class {cls} (a PD pose law on the wrench interface)")
    print(f"  check it:  tiltsitl controller check {spec}")
    print(f"  fly it:    tiltsitl fly eight --controller {spec}")
    return 0


def cmd_controller_check(args: argparse.Namespace) -> int:
    from autopilot.control import load_law
    from params import load_airframe
    from sim.lawcheck import check_law

    law = load_law(args.spec)
    rep = check_law(law, load_airframe(args.airframe), seed=args.seed)
    emit_json(args, rep.as_dict())
    if not json_mode(args):
        print(f"controller {law.name} ({law.source.describe()}) on {rep.airframe}:")
        for c in rep.checks:
            print(f"  {'ok  ' if c.ok else 'FAIL'} {c.name:<14}{c.detail}")
        print("result: " + ("OK" if rep.ok else "FAILED"))
    return 0 if rep.ok else 1


def cmd_controller_list(args: argparse.Namespace) -> int:
    from autopilot.control import registered

    rows = []
    for name, info in registered().items():
        rows.append({"name": name, "description": info.description, "source": info.source.as_dict(),
                     "origin": f"{info.cls.__module__}:{info.cls.__qualname__}",
                     "capabilities": info.capabilities.as_dict(),
                     "parameters": [{"name": s.name, "default": s.default, "min": s.min, "max": s.max, "unit": s.unit,
                                     "type": s.type, "description": s.description} for s in info.parameters]})
    emit_json(args, rows)
    if json_mode(args):
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        caps = [k.replace("_", " ") for k, v in r["capabilities"].items() if v and k != "rate_hz"]
        if r["capabilities"]["rate_hz"]:
            caps.append(f"{r['capabilities']['rate_hz']:g} Hz only")
        where = r["source"]["kind"] + ("" if r["source"]["kind"] == "builtin" else f" {r['source']['spec']}")
        print(f"{r['name']:<{width}}  {r['description']}")
        print(f"{'':<{width}}  {where}: {r['origin']}" + (f"; {', '.join(caps)}" if caps else ""))
        if args.params:
            for p in r["parameters"]:
                print(f"{'':<{width}}    {p['name']:<16} {p['default']:<10g} [{p['min']:g}, {p['max']:g}] "
                      f"{p['unit']:<12} {p['description']}")
    print("your own: --controller FILE.py:Class or package.module:Class; an installed package registers laws "
          "under the entry-point group tiltsitl.controllers")
    return 0


def register(sub) -> None:
    p = sub.add_parser("controller", help="your own control law: write one, check it, list the laws",
                       description="Write a template control law, run the control-law contract on a law, list the "
                                   "registered laws (built-in and installed packages').")
    c_sub = p.add_subparsers(dest="controller_command", metavar="ACTION", required=True)
    p_new = c_sub.add_parser("new", help="write a short, commented template law (a PD pose law)",
                             description="Write NAME.py in --dir: a PD pose law on the wrench interface, "
                                         "declared with @control_law, that flies `hover` and `eight` as written.")
    p_new.add_argument("name", metavar="NAME", help="the law's name (lower case, digits, '-', '_')")
    p_new.add_argument("--dir", default=".", metavar="DIR", help="where to write NAME.py (default: .)")
    p_new.add_argument("--force", action="store_true", help="overwrite an existing file")
    p_new.set_defaults(func=cmd_controller_new)
    p_chk = c_sub.add_parser("check", help="run the control-law contract on a law and print a report",
                             description="Zero error at the hover trim gives the trim wrench; finite, bounded "
                                         "output over 10,000 random states; deterministic; reset() works; the "
                                         "declared parameters valid; the time per call against the 250 Hz loop's "
                                         "budget. Exit 0 when every check passes, 1 when one fails, 2 for bad input.")
    p_chk.add_argument("spec", metavar="LAW", help="a registered name, FILE.py:Class or package.module:Class")
    p_chk.add_argument("--airframe", type=airframe, default="tiltarm",
                       help="the belief airframe to check it on (default: tiltarm)")
    p_chk.add_argument("--seed", type=int, default=0, help="seed of the random states (default 0)")
    add_json(p_chk, "the report")
    p_chk.set_defaults(func=cmd_controller_check)
    p_ls = c_sub.add_parser("list", help="the registered laws with their sources",
                            description="The built-in laws and those of installed packages (entry points "
                                        "tiltsitl.controllers): name, description, where from, capabilities.")
    p_ls.add_argument("--params", action="store_true", help="also each law's declared parameters")
    add_json(p_ls, "the laws")
    p_ls.set_defaults(func=cmd_controller_list)
