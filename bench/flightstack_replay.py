"""Benchmark: the flight-control process's CPU per HIL sample, without sockets or scheduling.

    python bench/flightstack_replay.py [--samples 5000] [--runs 8]

5,000 sensor samples of a vehicle hovering on the `eight`'s start (IMU with noise, the position
source and the ground truth at 50 Hz) are encoded once; each run builds the flight stack as
``python -m autopilot --scenario eight`` does, with a socket that sends nowhere, and feeds them
through ``FlightStackProcess.handle`` (parse, decode, estimator, modes, controller, allocation,
answer), timed with ``time.process_time`` (CPU time: the other process and the scheduler do not
enter it). Prints each run and the minimum and median, in microseconds per sample.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.app import build_flight_stack, build_parser  # noqa: E402
from autopilot.mavlink import hil  # noqa: E402
from autopilot.mavlink.dialect import SIM_COMPONENT  # noqa: E402
from autopilot.mavlink.wire import Framer  # noqa: E402


class _Nowhere:
    def sendto(self, data, addr) -> None:
        pass

    def close(self) -> None:
        pass


def datagrams(n: int) -> list[bytes]:
    mav = Framer(1, SIM_COMPONENT)
    rng = np.random.default_rng(0)
    g = 9.80665
    out = []
    for k in range(n):
        t_us = k * 4000
        parts = []
        if k % 5 == 0:
            parts.append(hil.encode_position(mav, t_us, [0.0, 0.0, -2.5], [0.0, 0.0, 0.0]))
            parts.append(hil.encode_truth(mav, t_us, [0.0, 0.0, -2.5], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                                          [0.0, 0.0, 0.0], [0.0, 0.0, -g]))
        a = rng.normal(0.0, 0.05, 3) + [0.0, 0.0, -g]
        w = rng.normal(0.0, 0.005, 3)
        parts.append(hil.encode_sensor(mav, t_us, a, w, [0.2, 0.0, 0.4], 2.5))
        out.append(b"".join(parts))
    return out


def one_run(data: list[bytes]) -> float:
    fs = build_flight_stack(build_parser().parse_args(["--hil", "udpout:127.0.0.1:45999", "--scenario", "eight"]))
    fs.sock.close()
    fs.sock = _Nowhere()
    gc.freeze()
    t0 = time.process_time()
    for d in data:
        fs.handle(d, fs.peer)
    return (time.process_time() - t0) / len(data) * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--runs", type=int, default=8)
    args = ap.parse_args()
    data = datagrams(args.samples)
    runs = []
    for i in range(args.runs):
        runs.append(one_run(data))
        print(f"run {i + 1}: {runs[-1]:.1f} us per sample", flush=True)
    print(f"flight stack CPU per sample: min {min(runs):.1f} us, median {statistics.median(runs):.1f} us "
          f"over {args.runs} runs of {args.samples} samples")
    return 0


if __name__ == "__main__":
    sys.exit(main())
