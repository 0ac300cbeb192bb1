"""Memory of a long SITL run: ``tiltsitl run --scenario hover --speed 20`` for an hour of
simulated flight (``--duration 3600``), its processes' resident memory (launcher, physics, flight
stack) sampled every second against the simulated time its ``flight.ulg`` has reached.

Prints the growth from the first simulated minute to the end, per process and in all, and the
baseline measured in the same run: the same flight, shorter, keeping the ``.npz`` logs in memory
(``--log`` and ``--autopilot-log``, what every run folder did before its one log was the ULog),
its growth per simulated hour. The target (issue 29): under 20 MB for the hour.

    .venv/bin/python bench/memory.py [--duration 3600] [--baseline 300] [--speed 20]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from params.ulog import last_timestamp  # noqa: E402

ROLES = {"-m sim.cli": "launcher", "-m sim ": "physics", "-m autopilot": "flight stack"}
SETTLE_S = 60.0                 #: simulated seconds before the first reading (start-up allocations done)


def _tree(root: int) -> dict[str, int]:
    """pid of each role below (and at) ``root``."""
    procs = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            cmd = open(f"/proc/{d}/cmdline", "rb").read().replace(b"\0", b" ").decode(errors="replace")
            ppid = int(open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        procs[int(d)] = (ppid, cmd + " ")
    below, frontier = {root}, {root}
    while frontier:
        frontier = {p for p, (pp, _) in procs.items() if pp in frontier} - below
        below |= frontier
    out = {}
    for pid in below:
        cmd = procs.get(pid, (0, ""))[1]
        for key, role in ROLES.items():
            if key in cmd:
                out[role] = pid
    return out


def _rss_mb(pid: int) -> float | None:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def flight(duration: float, speed: float, npz: bool) -> dict:
    """One run: (simulated s, {role: rss MB}) readings, the wall seconds, the simulated seconds."""
    with tempfile.TemporaryDirectory() as tmp:
        port = 24_000 + os.getpid() % 1000
        cmd = [sys.executable, "-m", "sim.cli", "run", "--scenario", "hover", "--duration", str(duration),
               "--speed", str(speed), "--log-dir", tmp, "--log-stamp", "bench/memory", "--hil-port", str(port)]
        if npz:
            cmd += ["--log", os.path.join(tmp, "sim.npz"), "--autopilot-log", os.path.join(tmp, "ap.npz")]
        ulog = os.path.join(tmp, "bench", "memory", "flight.ulg")
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        readings = []
        while proc.poll() is None:
            time.sleep(1.0)
            roles = _tree(proc.pid)
            t_us = last_timestamp(ulog, tail=1 << 18) if os.path.exists(ulog) else None
            rss = {role: _rss_mb(pid) for role, pid in roles.items()}
            if t_us is not None and len(rss) == 3 and None not in rss.values():
                readings.append((t_us * 1e-6, rss))
        wall = time.monotonic() - t0
        if proc.returncode != 0:
            raise SystemExit(f"bench/memory.py: {' '.join(cmd)} exited {proc.returncode}")
    return {"readings": readings, "wall_s": wall, "simulated_s": readings[-1][0] if readings else 0.0}


def growth(run: dict) -> tuple[float, dict[str, float], float, float]:
    """(simulated s measured over, growth MB by role, first total MB, last total MB)."""
    rs = [r for r in run["readings"] if r[0] >= SETTLE_S]
    if len(rs) < 2:
        raise SystemExit("bench/memory.py: the run was too short to measure (under a simulated minute)")
    (t_a, a), (t_b, b) = rs[0], rs[-1]
    return t_b - t_a, {k: b[k] - a[k] for k in a}, sum(a.values()), sum(b.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=3600.0, help="simulated seconds of the flat run (3600)")
    ap.add_argument("--baseline", type=float, default=300.0, help="simulated seconds of the npz run (300)")
    ap.add_argument("--speed", type=float, default=20.0, help="--speed of both runs (20)")
    args = ap.parse_args()
    base = flight(args.baseline, args.speed, npz=True)
    flat = flight(args.duration, args.speed, npz=False)
    for name, run in (("npz logs kept (baseline)", base), ("flight.ulg only", flat)):
        span, by_role, first, last = growth(run)
        per_hour = sum(by_role.values()) * 3600.0 / span
        print(f"{name}: {run['simulated_s']:.0f} s simulated in {run['wall_s']:.0f} s wall "
              f"({run['simulated_s'] / run['wall_s']:.1f}x); RSS {first:.1f} -> {last:.1f} MB over {span:.0f} s "
              f"from t = {SETTLE_S:.0f} s: " + ", ".join(f"{k} {v:+.1f} MB" for k, v in sorted(by_role.items()))
              + f"; {per_hour:+.1f} MB per simulated hour")
        run["per_hour"] = per_hour
        run["growth"] = sum(by_role.values())
    print(f"growth of the hour: {flat['growth']:+.1f} MB (target < 20 MB); the baseline grows "
          f"{base['per_hour'] / max(flat['per_hour'], 1e-3):.0f}x as fast ({base['per_hour']:.0f} MB per hour)")


if __name__ == "__main__":
    main()
