"""Benchmark: what the flight log (``autopilot.logger``, ULog) costs the flight stack per sample.

    python bench/ulog.py [--runs 5] [--seconds 20]

The flight core of the SITL's flight stack (tilt-arm, geometric law at 250 Hz, flying the
``hover`` scenario on a synthetic truth) stepped at the 500 Hz sample rate, with and without a
:class:`autopilot.logger.FlightLogger` writing ``flight.ulg`` (a temporary directory), each timed
with ``time.process_time`` over ``--seconds`` of simulated time; median of ``--runs``. Prints
the CPU per sample of each, the logger's share, the file's size per simulated second and the
writer's memory (its buffer of whole messages, which does not grow with the flight).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.core import FlightCore  # noqa: E402
from autopilot.logger import FlightLogger  # noqa: E402
from autopilot.mavlink.hil import ActuatorMap  # noqa: E402
from autopilot.messages import VehicleState  # noqa: E402
from params import load_airframe  # noqa: E402

SAMPLE_US = 2000


def one_run(seconds: float, logged: bool, folder: str) -> tuple[float, int, int]:
    """(CPU s, samples, bytes written) of one flight."""
    core = FlightCore(load_airframe("tiltarm"), "geometric", 250.0, "hover", "truth")
    logger = FlightLogger(os.path.join(folder, "flight.ulg"), core, 1, ActuatorMap.of(core.af)) if logged else None
    accel, gyro = np.array([0.0, 0.0, -9.81]), np.zeros(3)
    n = int(seconds * 1e6 / SAMPLE_US)
    states = [VehicleState(t=k * SAMPLE_US * 1e-6, position=np.array([0.0, 0.0, -1.0]), velocity=np.zeros(3),
                           quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3),
                           acceleration=np.zeros(3)) for k in range(n)]
    t0 = time.process_time()
    for k in range(n):
        core.step(k * SAMPLE_US, None, None, states[k])
        if logger is not None:
            logger.update(k * SAMPLE_US, accel, gyro)
    cpu = time.process_time() - t0
    size = 0
    if logger is not None:
        logger.close()
        size = os.path.getsize(logger.path)
    return cpu, n, size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run (default 20)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        one_run(1.0, True, tmp)                                        # warm-up: kernels, imports
        plain = [one_run(args.seconds, False, tmp) for _ in range(args.runs)]
        logged = [one_run(args.seconds, True, tmp) for _ in range(args.runs)]
    n = plain[0][1]
    us_plain = statistics.median(c for c, _, _ in plain) / n * 1e6
    us_logged = statistics.median(c for c, _, _ in logged) / n * 1e6
    size = logged[0][2]
    from params.ulog import FLUSH_BYTES

    print(f"flight core, {args.seconds:g} s at {1e6 / SAMPLE_US:g} Hz samples, median of {args.runs}:")
    print(f"  without the log: {us_plain:.1f} us per sample")
    print(f"  with flight.ulg: {us_logged:.1f} us per sample (the logger {us_logged - us_plain:.1f} us, "
          f"x{us_logged / us_plain:.2f})")
    print(f"  file: {size / args.seconds / 1e3:.1f} kB per simulated second ({size * 3600 / args.seconds / 1e6:.0f} MB "
          f"per simulated hour); the writer's memory: at most its {FLUSH_BYTES // 1024} kB buffer")
    return 0


if __name__ == "__main__":
    sys.exit(main())
