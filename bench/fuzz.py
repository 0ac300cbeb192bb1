"""Benchmark: a million valid-CRC random MAVLink frames sprayed at a flying SITL.

    python bench/fuzz.py [--frames 1000000] [--pool 20000] [--rate 5000] [--duration 600] [--seed 0]
                         [--json FILE]

The SITL flies the `hover` scenario in lockstep (``tiltsitl run --scenario hover``) with a GCS and
an API link. Three runs of the same seed, in this order:

1. **baseline**: nobody sends anything to the vehicle;
2. **foreign**: the frames go to the flight stack from the GCS and the API peers' own ports (so
   they pass its address filter and reach the parser, the target filter and the handlers) and to
   the physics' HIL port from a stranger's port; every message of the common dialect, random
   fields (NaN, +-inf, extremes; ``tests/fuzz_frames.py``), a correct CRC. A frame that may
   address a vehicle carries the target system 42: the flight stack must not obey it;
3. **signed-off**: the vehicle runs with ``--signing-key``; the same frames, now addressed to it
   (target 0 or 1), unsigned: every one must be refused.

After each spray the sprayer asks for a parameter (PARAM_REQUEST_READ) and times the answer: the
vehicle still answers. Reported per run:

- frames sent per port and per second, paced at ``--rate`` per port (what the flight stack
  reads beside its lockstep loop);
- the flight stack's refused-frame counter (foreign targets, unknown messages, bad signatures:
  it shows that the frames arrived);
- crashes (a process that did not exit 0, or a traceback: must be 0);
- the hover error (truth against the setpoint, RMS and max over the run, mm), which must equal
  the baseline's to the bit: the physics' truth trajectories are compared array for array.

The frames are a pool of distinct random frames, sent round-robin (generating a random frame
costs more than sending one).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from autopilot.mavlink.dialect import SIM_COMPONENT, packer, parse_datagram, parser  # noqa: E402
from autopilot.mavlink.shell import free_udp_port  # noqa: E402
from fuzz_frames import MESSAGES, fields_of, pack, random_message  # noqa: E402
from sim.inprocess.metrics import sitl_metrics  # noqa: E402

FOREIGN = 42                      #: the target system of the frames of run 2 (not this vehicle)


def frame_pool(n: int, seed: int, target: str) -> tuple[list[bytes], list[bytes]]:
    """(GCS/API frames from system 255, HIL frames from system 1 / the sim component): ``target``
    'foreign' sets every target_system to :data:`FOREIGN`, 'ours' to 0 or 1."""
    rng = np.random.default_rng(seed)
    names = sorted(MESSAGES)
    gcs, sim = packer(255, 190), packer(1, SIM_COMPONENT)
    out_gcs, out_hil = [], []
    while len(out_gcs) < n:
        cls = MESSAGES[names[int(rng.integers(0, len(names)))]]
        msg = random_message(rng, cls)
        if any(f == "target_system" for f, _, _ in fields_of(cls)):
            msg.target_system = FOREIGN if target == "foreign" else int(rng.integers(0, 2))
        for mav, out in ((gcs, out_gcs), (sim, out_hil)):
            f = pack(msg, mav)
            if f is not None:
                out.append(f)
    return out_gcs, out_hil[:n]


def sitl_command(ports: dict, seed: int, duration: float, log: str, aplog: str, key: str | None) -> list[str]:
    cmd = [sys.executable, "-m", "sim.cli", "run", "--scenario", "hover", "--duration", repr(duration),
           "--seed", str(seed), "--hil-port", str(ports["hil"]), "--gcs", f"udpout:127.0.0.1:{ports['gcs']}",
           "--api", f"udpout:127.0.0.1:{ports['api']}", "--no-logs", "--log", log, "--autopilot-log", aplog]
    return cmd + (["--signing-key", key] if key else [])


def spray(ports: dict, pools, n_frames: int, stop: threading.Event, key: bytes | None = None,
          rate: float = 5000.0) -> dict:
    """Send ``n_frames`` round-robin: GCS peer -> flight stack, API peer -> flight stack,
    stranger -> physics; then ask for a parameter and time the answer."""
    gcs_frames, hil_frames = pools
    socks = {}
    for name in ("gcs", "api"):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", ports[name]))
        s.settimeout(30.0)
        socks[name] = s
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    vehicle = socks["gcs"].recvfrom(4096)[1]                   # its first telemetry: where it listens
    sent = {"gcs": 0, "api": 0, "hil": 0}
    hil = ("127.0.0.1", ports["hil"])
    k = 0
    t0 = time.perf_counter()
    while k < n_frames and not stop.is_set():
        i = k // 3
        for name, sock, frame, addr in (("gcs", socks["gcs"], gcs_frames[i % len(gcs_frames)], vehicle),
                                        ("api", socks["api"], gcs_frames[(i + 7) % len(gcs_frames)], vehicle),
                                        ("hil", stranger, hil_frames[i % len(hil_frames)], hil)):
            try:
                sock.sendto(frame, addr)
                sent[name] += 1
            except OSError:
                pass                                            # the run ended
        k += 3
        if k % 300 == 0:
            # paced at ``rate`` frames/s per port: a flood faster than the flight stack reads
            # would only measure the kernel dropping datagrams from a full socket buffer
            ahead = t0 + (k / 3) / rate - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
            for s in socks.values():
                _drain(s)
    wall = time.perf_counter() - t0
    answer = _ask_param(socks["api"], vehicle, key)
    for s in (*socks.values(), stranger):
        s.close()
    return {"sent": sent, "wall_s": round(wall, 2), "frames_per_s": {p: round(v / wall) for p, v in sent.items()},
            "param_answer_ms": answer}


def _drain(sock) -> None:
    sock.setblocking(False)
    try:
        while True:
            sock.recvfrom(4096)
    except (BlockingIOError, OSError):
        pass
    finally:
        sock.setblocking(True)
        sock.settimeout(30.0)


def _ask_param(sock, vehicle, key: bytes | None, name: str = "COM_DL_LOSS_T") -> float | None:
    """PARAM_REQUEST_READ from the API peer (signed with ``key`` if given); the ms to the
    PARAM_VALUE, None when none came in 5 s."""
    from autopilot.mavlink.signing import sign_with, timestamp_of

    mav, rx = packer(255, 190), parser()
    if key is not None:
        sign_with(mav, key, timestamp_of(time.time()))
    sock.settimeout(0.1)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 5.0:
        sock.sendto(mav.param_request_read_encode(1, 1, name.encode(), -1).pack(mav), vehicle)
        try:
            data, _ = sock.recvfrom(4096)
        except (TimeoutError, OSError):
            continue
        for m in parse_datagram(rx, data)[0]:
            if m.get_type() == "PARAM_VALUE" and m.param_id == name:
                return round((time.perf_counter() - t0) * 1000, 1)
    return None


def one_run(label: str, args, pools, key: str | None, tmp: str) -> dict:
    ports = {"hil": free_udp_port(), "gcs": free_udp_port(), "api": free_udp_port()}
    log, aplog = os.path.join(tmp, f"{label}.npz"), os.path.join(tmp, f"{label}-ap.npz")
    proc = subprocess.Popen(sitl_command(ports, args.seed, args.duration, log, aplog, key), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    out_lines = []
    reader = threading.Thread(target=lambda: out_lines.extend(proc.stdout), daemon=True)
    reader.start()
    stop = threading.Event()
    res = {"run": label}
    try:
        if pools is not None:
            from params.signing import read_key

            res.update(spray(ports, pools, args.frames, stop, None if key is None else read_key(key), args.rate))
        proc.wait(timeout=3600)
    finally:
        stop.set()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.join(timeout=5)
    out = "".join(out_lines)
    res["exit_code"] = proc.returncode
    res["crashes"] = int(proc.returncode != 0) + out.count("Traceback")
    sim, ap = np.load(log), np.load(aplog)
    m = sitl_metrics(sim, ap)
    res["hover_pos_err_rms_mm"] = round(m["pos_err_rms_m"] * 1000, 3)
    res["hover_pos_err_max_mm"] = round(m["pos_err_max_m"] * 1000, 3)
    res["flight_stack_refused"] = int(ap["dropped"])
    res["x"] = sim["x"]
    refused = [ln for ln in out.splitlines() if "signing refused" in ln]
    if refused:
        res["signing_said"] = refused[-1].strip()
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000, help="frames per spray run, all ports (default 1e6)")
    ap.add_argument("--pool", type=int, default=20_000, help="distinct random frames (default 20000)")
    ap.add_argument("--duration", type=float, default=600.0,
                    help="simulated seconds of hover: longer than the spray lasts (default 600)")
    ap.add_argument("--rate", type=float, default=5000.0, help="frames per second per port (default 5000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    from params.signing import new_key, write_key

    t = time.perf_counter()
    foreign = frame_pool(args.pool, args.seed, "foreign")
    ours = frame_pool(args.pool, args.seed + 1, "ours")
    print(f"pools of {args.pool} frames built in {time.perf_counter() - t:.1f} s", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        key = os.path.join(tmp, "k.key")
        write_key(key, new_key())
        runs = [one_run("baseline", args, None, None, tmp)]
        runs.append(one_run("foreign", args, foreign, None, tmp))
        runs.append(one_run("signed-off", args, ours, key, tmp))
    base = runs[0]["x"]
    for r in runs:
        r["same_flight_as_baseline"] = bool(np.array_equal(r.pop("x"), base))
        print(json.dumps(r), flush=True)
    ok = all(r["crashes"] == 0 and r["same_flight_as_baseline"] for r in runs) and all(
        r.get("param_answer_ms") is not None and sum(r["sent"].values()) >= args.frames for r in runs[1:])
    print("verdict:", "0 crashes, the same flight to the bit, the vehicle answers" if ok else "FAILED")
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": runs}, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
