"""Campaign throughput: flights per second of the ``serial``, ``local`` and ``dask`` engines on
the same campaign in the same run, and the parallel efficiency.

    python bench/campaign.py [--campaign inertia] [--workers 2] [--repeat 1] [--json]

Each engine runs the whole campaign as a user would (``tiltsitl campaign run NAME --engine E
--workers N --quiet --no-plots --json``, a fresh process each time, into a temporary
directory); the engines are interleaved when repeated, and the medians are printed. Figures:

- ``wall_s``: the flights (the engine's run, from the summary), and ``command_s``: the whole
  command (imports, expansion, worker start-up, summary);
- ``flights_per_s`` = flights / wall_s; ``efficiency`` = serial wall / (workers x parallel wall);
- whether every engine wrote the same ``results.jsonl`` lines as ``serial`` (wall times aside).

Targets (on the project's 2-core machine): ``inertia`` (180 flights) within 60 s with ``local`` and
2 workers, efficiency >= 0.85.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

WALL_KEYS = ("wall_s", "wall_time_s")


def run(campaign: str, engine: str, workers: int, out: Path) -> dict:
    cmd = [sys.executable, "-m", "sim.cli", "campaign", "run", campaign, "--engine", engine, "--workers",
           str(workers), "--out", str(out), "--quiet", "--no-plots", "--json"]
    t0 = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True)
    command_s = time.monotonic() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
    s = json.loads(done.stdout)
    return {"engine": engine, "workers": s["workers"], "flights": s["flights"], "failed": len(s["failed"]),
            "wall_s": s["wall_s"], "command_s": command_s, "flights_per_s": s["flights"] / s["wall_s"]}


def lines(out: Path) -> dict:
    recs = {}
    for line in (out / "results.jsonl").read_text().splitlines():
        r = json.loads(line)
        for k in WALL_KEYS:
            r.pop(k, None)
        recs[r["id"]] = r
    return recs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--campaign", default="inertia", help="a built-in campaign or a spec (default inertia)")
    ap.add_argument("--workers", type=int, default=2, help="workers of local and dask (default 2)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each engine, interleaved (default 1)")
    ap.add_argument("--engines", default="serial,local,dask", help="comma-separated (default serial,local,dask)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    engines = args.engines.split(",")
    runs: dict[str, list[dict]] = {e: [] for e in engines}
    same: dict[str, bool] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for engine in engines:
                out = Path(tmp) / f"{engine}{k}"
                r = run(args.campaign, engine, 1 if engine == "serial" else args.workers, out)
                runs[engine].append(r)
                print(f"  run {k + 1}: {engine:<6} {r['flights']} flights in {r['wall_s']:.1f} s "
                      f"({r['command_s']:.1f} s command) = {r['flights_per_s']:.2f} flights/s", file=sys.stderr)
                if engine != "serial" and "serial" in engines:
                    same[engine] = same.get(engine, True) and lines(out) == lines(Path(tmp) / f"serial{k}")
    med = {e: {key: statistics.median(r[key] for r in rs) for key in ("wall_s", "command_s", "flights_per_s")}
           for e, rs in runs.items()}
    report = {"campaign": args.campaign, "repeat": args.repeat, "workers": args.workers, "median": med,
              "runs": runs, "same_results_as_serial": same}
    if "serial" in med:
        for e in engines:
            if e != "serial":
                med[e]["efficiency"] = med["serial"]["wall_s"] / (args.workers * med[e]["wall_s"])
                med[e]["speedup"] = med["serial"]["wall_s"] / med[e]["wall_s"]
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"campaign {args.campaign}: medians of {args.repeat} run(s), {args.workers} workers")
    for e, m in med.items():
        extra = (f", speedup {m['speedup']:.2f}, efficiency {m['efficiency']:.2f}, same results as serial: "
                 f"{same.get(e)}") if "efficiency" in m else ""
        print(f"  {e:<6} {m['wall_s']:6.1f} s flights, {m['command_s']:6.1f} s command, "
              f"{m['flights_per_s']:.2f} flights/s{extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
