"""``tiltsitl bench sitl``: SITL throughput in lockstep and step lateness in real time.

Three measurements, in the same run so that the ratio means something on a loaded machine:

1. **Ceiling**: a bare two-process pymavlink ping-pong over UDP loopback, one HIL_SENSOR packed
   and sent, one HIL_ACTUATOR_CONTROLS parsed, packed and answered per step, no other work
   (this process pings, ``python -m autopilot.mavlink.ceiling --pong PORT`` answers; the
   bare pymavlink calls live in ``autopilot.mavlink.ceiling``). Both ends on one CPU,
   as the launcher places the lockstep SITL (the ratio compares like with like); the unpinned
   figure is reported beside it.
2. **Lockstep**: the real SITL (tilt-arm, geometric law, estimator, default noise; 250 Hz
   control and sensors, 1 kHz physics) flying ``eight`` for ``seconds`` of simulated time;
   control steps per wall second of the physics' loop (start-up excluded).
3. **Real time** at ``--speed 1``: ``hover`` for ``rt_seconds``; how late each sample left
   against its wall-clock deadline (p50, p99).
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

from autopilot.mavlink.ceiling import ceiling
from autopilot.mavlink.shell import free_udp_port


def _sitl_run(scenario: str, seconds: float, speed: float | None) -> dict:
    from sim.cli.launcher import launch
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "sim.npz")
        import contextlib
        import io
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            rc = launch("tiltarm", "geometric", scenario, hil_port=free_udp_port(), duration=seconds, speed=speed,
                        log=log)
        if rc != 0:
            raise RuntimeError(f"the SITL run failed (exit {rc}):\n{out.getvalue()}")
        d = np.load(log)
        return {"samples": int(d["x"].shape[0]), "wall_s": float(d["run_wall_s"]),
                "lateness_s": np.asarray(d["lateness_s"]), "resends": int(d["resends"])}


def bench_sitl(seconds: float = 20.0, rt_seconds: float = 10.0, ceiling_seconds: float = 3.0) -> dict:
    control_rate, physics_rate = 250.0, 1000.0
    ceil = ceiling(ceiling_seconds, pin=True)
    ceil_unpinned = ceiling(ceiling_seconds, pin=False)
    run = _sitl_run("eight", seconds, None)
    steps = run["samples"] / run["wall_s"]
    rt = _sitl_run("hover", rt_seconds, 1.0)
    late = rt["lateness_s"] * 1e3
    return {"control_rate_hz": control_rate, "physics_rate_hz": physics_rate, "steps_per_s": steps,
            "real_time_factor": steps / control_rate, "ceiling_steps_per_s": ceil,
            "ratio_to_ceiling": steps / ceil, "ceiling_unpinned_steps_per_s": ceil_unpinned,
            "lateness_p50_ms": float(np.percentile(late, 50)),
            "lateness_p99_ms": float(np.percentile(late, 99)), "lockstep_sim_s": seconds,
            "lockstep_resends": run["resends"], "realtime_sim_s": rt_seconds}

