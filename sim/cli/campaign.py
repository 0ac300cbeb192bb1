"""``tiltsitl campaign list | run | resume | replay``: robustness campaigns (``sim.campaign``)."""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

from params.campaign import builtin_campaigns, load_campaign
from params.cli import add_json, check_output_dir, emit_json, json_mode, output_file
from params.errors import BadInput, InternalError


def _count(spec) -> int:
    from sim.campaign.plan import expand

    return len(expand(spec, deep=False))


def cmd_campaign_list(args: argparse.Namespace) -> int:
    rows = []
    for name in builtin_campaigns():
        spec = load_campaign(name)
        rows.append({"name": name, "flights": _count(spec), "section": spec.section, "laws": list(spec.laws),
                     "scenario": spec.scenario, "description": spec.description})
    emit_json(args, rows)
    if json_mode(args):
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        sec = f" (thesis §{r['section']})" if r["section"] else ""
        print(f"{r['name']:<{width}}  {r['flights']:>5} flights  {r['description']}{sec}")
    return 0


def _delay_list(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip() != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--delay takes a comma-separated list of integers, got {text!r}") from None


def _workers(args) -> int:
    if args.workers is not None:
        if args.workers < 1:
            raise BadInput(f"--workers must be at least 1, got {args.workers}")
        return args.workers
    return 1 if args.engine == "serial" else (os.cpu_count() or 1)


#: the options that choose a campaign's flights (besides its spec): campaign.json's "overrides"
RESUMED = ("n", "delay", "seed", "controller")
_OPTION = {"n": "--n", "delay": "--delay", "seed": "--seed", "controller": "--controller"}


def _resume_options(args: argparse.Namespace, spec, out: Path) -> None:
    """``--resume`` into ``out``: the options the campaign there was run with, where ``args``
    gives none; BadInput naming the difference where ``args`` contradicts them (another
    campaign, ``--controller``, ``--delay``, ``--seed``, a smaller ``--n``): a resume continues the
    same flights or refuses. A larger ``--n`` extends the campaign: its first draws are the
    flights already flown (``sim.campaign.plan``: seeds by ``SeedSequence.spawn``)."""
    from sim.campaign.results import META, load_meta

    if not (out / META).exists():
        return                                   # nothing to continue: a first run
    meta = load_meta(out)
    if meta.get("campaign") != spec.name:
        raise BadInput(f"--resume of a different campaign: {out} holds {meta.get('campaign')!r}, not {spec.name!r} "
                       f"(`tiltsitl campaign resume {shlex.quote(str(out))}` continues it)")
    recorded = meta.get("overrides") or {}
    for key in RESUMED:
        given, was = _given(getattr(args, key)), _given(recorded.get(key))
        if given is None:
            setattr(args, key, was if was is not None else ([] if key == "controller" else None))
        elif key == "n" and given >= (was if was is not None else spec.samples):
            continue                             # more draws: the same first ones (common random numbers) and more
        elif given != was:
            said = "the spec's default" if was is None else " ".join(
                f"{_OPTION[key]} {_shown(v)}" for v in (was if key == "controller" else [was]))
            raise BadInput(f"--resume: {out} was run with {said}, not {_OPTION[key]} {_shown(given)}: give "
                           f"the same options or none (`tiltsitl campaign resume {shlex.quote(str(out))}`)")


def _given(v):
    """An option's value, None when not given (an empty ``--controller`` list too)."""
    return None if v is None or v == [] else v


def _shown(v) -> str:
    return ",".join(str(x) for x in v) if isinstance(v, list) and v and isinstance(v[0], int) else (
        " ".join(map(str, v)) if isinstance(v, list) else str(v))


def cmd_campaign_resume(args: argparse.Namespace) -> int:
    """``tiltsitl campaign resume DIR``: ``run`` of the campaign in DIR with the options it had."""
    from sim.campaign.results import load_meta

    meta = load_meta(args.dir)
    spec_file, name = meta.get("spec_file"), meta.get("campaign")
    if spec_file and Path(spec_file).is_file():
        args.campaign = spec_file
    elif name in builtin_campaigns():
        args.campaign = name
    else:
        raise BadInput(f"{args.dir}: its campaign's spec {spec_file} is gone (and {name!r} is not a built-in): "
                       "`tiltsitl campaign run SPEC.toml --out DIR --resume` with the spec")
    args.out, args.resume = args.dir, True
    for key in RESUMED:
        setattr(args, key, [] if key == "controller" else None)
    return cmd_campaign_run(args)


def cmd_campaign_run(args: argparse.Namespace) -> int:
    from autopilot.mavlink.shell import StopSignal
    from sim.campaign.plan import defining_part, expand
    from sim.campaign.runner import run_campaign

    spec = load_campaign(args.campaign)
    out = Path(args.out) if args.out else Path("campaigns") / spec.name
    check_output_dir(out, "--out")                  # before a flight, not after the first one
    if args.resume:
        _resume_options(args, spec, out)
    if args.controller:
        # the campaign's flights with these laws instead of its own (a claim about a law that
        # does not fly is dropped)
        spec = dataclasses.replace(spec, laws=tuple(args.controller),
                                   claims={k: v for k, v in spec.claims.items() if k in args.controller})
    if args.address is not None and args.engine != "dask":
        raise BadInput("--address is for --engine dask")
    workers = _workers(args)
    plans = expand(spec, n=args.n, delays=args.delay, seed=args.seed)
    meta = {"campaign": spec.name, "spec_file": spec.file, "defining": defining_part(spec, plans[0].duration_s),
            "overrides": {k: _given(getattr(args, k)) for k in RESUMED}, "flights": len(plans)}
    stop = StopSignal()
    try:
        res = run_campaign(spec, plans, meta, out, args.engine, workers, args.address, args.resume, stop=stop,
                           progress=not args.quiet, plots=not args.no_plots)
    finally:
        stop.restore()
    s = res.summary
    emit_json(args, s)
    if not json_mode(args):
        print_summary(s, res.out, len(res.plots))
    if res.interrupted:
        print(f"tiltsitl: campaign interrupted: {s['done']} of {s['flights']} flights in {res.out / 'results.jsonl'}; "
              f"`tiltsitl campaign resume {shlex.quote(str(res.out))}` continues it", file=sys.stderr)
        return stop.exit_code or 1
    return 0


def print_summary(s: dict, out: Path, n_plots: int = 0) -> None:
    """The run's summary as ``campaign run`` prints it: the verdicts, a line per group (no worst
    error for a group none of whose flights was flown yet), the files written (``n_plots``)."""
    from sim.campaign.results import progress_line

    v = s["verdicts"]
    print(f"campaign {s['campaign']}: {progress_line(s)}: {v['stable']} stable, {v['degraded']} degraded, "
          f"{v['lost']} lost, {len(s['failed'])} failed; {s['flown']} flown by this run in {s['wall_s']:.1f} s = "
          f"{s['flights_per_s']:.2f} flights/s ({s['engine']}, {s['workers']} workers)")
    for g in s["groups"]:
        pos = "diverged" if g["pos_err_max_m"] is None else f"{g['pos_err_max_m']:.3f} m"
        att = "diverged" if g["att_err_max_deg"] is None else f"{g['att_err_max_deg']:.2f} deg"
        worst = f"worst {pos}, {att}" if g["flown"] else "none flown yet"     # (no worst of no flight)
        missing = f", {g['n'] - g['done']} not flown" if g["done"] < g["n"] else ""
        print(f"  {g['law']:<15} {g['set']:<28} delay {g['delay_samples']}: {g['stable']:>3}/{g['flown']:<3} stable, "
              f"{g['degraded']} degraded, {g['lost']} lost{missing}; {worst}")
    figures = f" and {n_plots} plots" if n_plots else ""
    print(f"wrote {out / 'results.jsonl'}, {out / 'summary.json'}, {out / 'summary.md'}{figures}")


def cmd_campaign_replay(args: argparse.Namespace) -> int:
    from sim.campaign.engines import fly_one
    from sim.campaign.flight import fly_plan
    from sim.campaign.plan import plan_from_record
    from sim.campaign.results import WALL_KEYS, find_record, load_meta

    meta = load_meta(args.dir)
    line = find_record(args.dir, args.id)
    plan = plan_from_record(meta["defining"], line)
    again, _ = fly_one(plan)
    diff = {k: (line.get(k), again.get(k)) for k in set(line) | set(again)
            if k not in WALL_KEYS and line.get(k) != again.get(k)}
    print(f"flight {plan.id}: {plan.coords['law']} on {plan.scenario}, set {plan.coords['set']}, sample "
          f"{plan.coords['sample']}, delay {plan.coords['delay_samples']}, seed {plan.seed}")
    if diff:
        for k, (a, b) in sorted(diff.items()):
            print(f"  {k}: recorded {a!r}, replayed {b!r}")
        print("replay DIFFERS from results.jsonl")
    else:
        n = len([k for k in line if k not in WALL_KEYS])
        print(f"replay equals its line in results.jsonl exactly ({n} values; wall times aside)")
    if args.plot or args.rrd:
        _, log = fly_plan(plan)
        if args.plot:
            from sim.inprocess.plot import plot_flight

            plot_flight(log, args.plot, f"{plan.coords['law']} on {plan.scenario}: {plan.coords['set']}, sample "
                                        f"{plan.coords['sample']}, delay {plan.coords['delay_samples']}")
            print(f"wrote {args.plot}")
        if args.rrd:
            _write_rrd(log, args.rrd)
    return 1 if diff else 0


def _write_rrd(log, rrd: str) -> None:
    """The flight as a Rerun recording, written by the ground station's replay (``tiltgcs
    replay``, run as its own process: only ``gcs`` imports rerun)."""
    from sim.inprocess.flightlog import write_flight_log

    with tempfile.TemporaryDirectory() as tmp:
        npz = os.path.join(tmp, "flight.npz")
        write_flight_log(log, npz)
        done = subprocess.run([sys.executable, "-m", "gcs", "replay", npz, "-o", rrd], capture_output=True, text=True)
    said = done.stderr.strip() or done.stdout.strip()
    if done.returncode == 2:                     # the replay refused its input (a path, a log): the user's
        raise BadInput(f"tiltgcs replay: {said}")
    if done.returncode != 0:
        raise InternalError(f"tiltgcs replay failed (exit {done.returncode}): {said}")
    print(f"wrote {rrd} (open it with `rerun {rrd}`)")


def _engine_options(p, engines) -> None:
    """The options of ``campaign run`` and ``campaign resume`` that say how, not what, to fly."""
    p.add_argument("--engine", choices=engines, default="local",
                   help="serial (this process), local (a process pool; default) or dask (the tiltsitl[dask] "
                        "extra: --address, or a local cluster started and stopped here)")
    p.add_argument("--workers", type=int, help="worker processes (default: the CPU count; serial: 1)")
    p.add_argument("--address", metavar="tcp://HOST:PORT", help="with --engine dask: a running scheduler")
    add_json(p, "summary.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar or lines")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def register(sub) -> None:
    """``tiltsitl campaign`` and its actions."""
    from sim.campaign import ENGINES
    from sim.cli.laws import law_spec

    p = sub.add_parser("campaign", help="robustness campaigns: many flights, in parallel, summarised",
                       description="Robustness campaigns (thesis chapter 4 and Monte-Carlo): every law of a "
                                   "campaign flown at every point of its perturbation dimensions, in-process "
                                   "with the SITL's flight core, serially, on a process pool or on a Dask "
                                   "cluster. See docs/campaigns.md.")
    c_sub = p.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)
    p_list = c_sub.add_parser("list", help="the built-in campaigns and their flight counts",
                              description="List the built-in campaigns (params/campaigns/*.toml) with their "
                                          "flight counts.")
    add_json(p_list, "the campaigns")
    p_list.set_defaults(func=cmd_campaign_list)
    p_run = c_sub.add_parser(
        "run", help="run a campaign", description="Run a campaign (a built-in's NAME or a SPEC.toml) into --out: "
        "results.jsonl (one line per flight as it finishes), summary.json, summary.md and PNG plots. "
        "Ctrl-C leaves a valid results.jsonl that --resume continues. Exit 0 when every flight was flown "
        "(stable or not), 130 after Ctrl-C, 2 for a bad spec or option.")
    p_run.add_argument("campaign", metavar="NAME|SPEC.toml", help="built-in: " + ", ".join(builtin_campaigns()))
    _engine_options(p_run, ENGINES)
    p_run.add_argument("--out", metavar="DIR", help="output directory (default: campaigns/NAME)")
    p_run.add_argument("--resume", action="store_true",
                       help="continue the campaign in --out: skip the flights it holds, fly the rest (and the "
                            "failed ones again), with the options it was run with where none are given (others "
                            "are refused); `campaign resume DIR` does the same")
    p_run.add_argument("--seed", type=int, help="root seed (default: the spec's)")
    p_run.add_argument("--n", type=int, help="the number of random draws or seed replicates (default: the spec's)")
    p_run.add_argument("--controller", type=law_spec, action="append", default=[], metavar="LAW",
                       help="fly this law instead of the campaign's `laws` (repeatable): a registered name, "
                            "FILE.py:Class or package.module:Class; a file's code and SHA-256 go with the flights "
                            "to every worker (a Dask cluster's too) and into campaign.json")
    p_run.add_argument("--delay", type=_delay_list, metavar="LIST",
                       help="extra control delays in samples, e.g. 0,1,2 (default: the spec's)")
    p_run.set_defaults(func=cmd_campaign_run)
    p_res = c_sub.add_parser("resume", help="continue an interrupted campaign exactly as it was run",
                             description="Continue the campaign in DIR: its spec and the options it was run "
                                         "with (--n, --delay, --seed, --controller) from DIR/campaign.json; "
                                         "the flights it holds are kept, the rest (and the failed ones) flown. "
                                         "Exit codes as `campaign run`.")
    p_res.add_argument("dir", metavar="DIR", help="the campaign's output directory")
    _engine_options(p_res, ENGINES)
    p_res.set_defaults(func=cmd_campaign_resume)
    p_rep = c_sub.add_parser("replay", help="fly one flight of a campaign again and compare",
                             description="Re-fly flight ID of the campaign in DIR from its recorded coordinates "
                                         "and seed; print whether its figures equal its line in results.jsonl "
                                         "(exit 0) or not (exit 1); optionally write its figure or recording.")
    p_rep.add_argument("dir", metavar="DIR", help="the campaign's output directory")
    p_rep.add_argument("id", metavar="ID", help="the flight's id (results.jsonl)")
    p_rep.add_argument("--rrd", type=output_file(".rrd"), metavar="FILE.rrd",
                       help="write the flight as a Rerun recording")
    p_rep.add_argument("--plot", type=output_file(".png"), metavar="FILE.png",
                       help="write the thesis-style flight figure")
    p_rep.set_defaults(func=cmd_campaign_replay)
