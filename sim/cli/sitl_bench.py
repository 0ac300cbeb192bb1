"""``tiltsitl bench sitl``: SITL throughput in lockstep and step lateness in real time.

Three measurements, in the same run so that the ratio means something on a loaded machine:

1. **Ceilings**: a bare two-process pymavlink ping-pong over UDP loopback, one HIL_SENSOR
   packed and sent, one HIL_ACTUATOR_CONTROLS parsed, packed and answered per step, no other
   work (this process pings, ``python -m autopilot.mavlink.ceiling --pong PORT`` answers; the
   bare pymavlink calls live in ``autopilot.mavlink.ceiling``). Both ends on one CPU,
   as the launcher places the lockstep SITL (the ratio compares like with like); the unpinned
   figure is reported beside it. The same ping-pong on the SITL's own link layer (the struct
   codec, one ``recvfrom_into`` per datagram) is the second ceiling: what the SITL would reach
   if its flight stack and physics cost nothing.
2. **Lockstep**: the real SITL (tilt-arm, geometric law, estimator, default noise; 250 Hz
   control and sensors, 1 kHz physics) flying ``eight`` for ``seconds`` of simulated time;
   control steps per wall second of the physics' loop (start-up excluded).
3. **Real time** at ``--speed 1``: ``hover`` for ``rt_seconds``; how late each sample left
   against its wall-clock deadline (p50, p99).
4. **Floor**: what the lockstep's own parts cost, measured here: the in-process flight of the
   same airframe, law, sensors and rates (``sim.campaign.flight.Lockstep``: sensors, estimator,
   modes, law, allocation, 1 kHz physics; no sockets), CPU per 250 Hz sample (median of three
   flights of ``seconds`` after a warm-up), plus one exchange of the struct ping-pong (the
   second ceiling's 1 / steps per s). The floor is 1 / (their sum) steps/s: the lockstep SITL
   runs its two processes one after the other on one CPU, so it cannot beat it; its ratio to
   the floor is what the telemetry, logging and link layer cost on top.

``profile``: the lockstep run again with ``--profile`` in both processes
(``autopilot.mavlink.shell.StageClock``): each process's CPU per step by stage (``flight_stack``:
syscalls, codec, estimator, modes, controller, allocation, other, gcs; ``physics``: sensors,
codec, syscalls, log, physics, battery), in microseconds, with the profiled run's own steps/s
(the marks cost a little, so it is slightly slower than the unprofiled run).
"""

from __future__ import annotations

import json
import os
import tempfile

import numpy as np

from autopilot.mavlink.ceiling import ceiling
from autopilot.mavlink.shell import free_udp_port


def _sitl_run(scenario: str, seconds: float, speed: float | None, profile: bool = False) -> dict:
    import contextlib
    import io

    from sim.cli.launcher import launch
    with tempfile.TemporaryDirectory() as tmp:
        log, ap_log = os.path.join(tmp, "sim.npz"), os.path.join(tmp, "autopilot.npz")
        extra = ["--profile"] if profile else []
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            rc = launch("tiltarm", "geometric", scenario, hil_port=free_udp_port(), duration=seconds, speed=speed,
                        log=log, autopilot_log=ap_log if profile else None, extra_sim=extra, extra_autopilot=extra)
        if rc != 0:
            raise RuntimeError(f"the SITL run failed (exit {rc}):\n{out.getvalue()}")
        d = np.load(log)
        run = {"samples": int(d["x"].shape[0]), "wall_s": float(d["run_wall_s"]),
               "lateness_s": np.asarray(d["lateness_s"]), "resends": int(d["resends"])}
        if profile:
            run["physics"] = json.loads(str(d["profile_us"]))
            run["flight_stack"] = json.loads(str(np.load(ap_log)["profile_us"]))
        return run


def core_seconds_per_sample(rate_hz: float, seconds: float, runs: int = 3) -> float:
    """CPU seconds per sample of the in-process flight the lockstep SITL runs across its two
    processes (the tilt-arm, geometric, the `eight`, the estimator on the default noise), median of
    ``runs`` flights of ``seconds`` after one warm-up flight (compiled kernels, tables)."""
    import statistics
    import time

    from params import load_airframe
    from sim.campaign.flight import FlightPlan, Lockstep, default_parameters

    plan = FlightPlan("bench-sitl", "tiltarm", "eight", "geometric", "estimator", rate_hz, seconds, (0.5, 30.0, 0.5),
                      default_parameters(), {}, 0)
    belief = load_airframe("tiltarm")
    Lockstep(plan, belief).run()
    cpus = []
    for _ in range(runs):
        flight = Lockstep(plan, belief)
        t0 = time.process_time()
        flight.run()
        cpus.append(time.process_time() - t0)
    return statistics.median(cpus) / (seconds * rate_hz)


def bench_sitl(seconds: float = 20.0, rt_seconds: float = 10.0, ceiling_seconds: float = 3.0,
               profile: bool = False) -> dict:
    control_rate, physics_rate = 250.0, 1000.0
    ceil = ceiling(ceiling_seconds, pin=True)
    ceil_unpinned = ceiling(ceiling_seconds, pin=False)
    from sim.cli.launcher import placement

    pin, spin_us = placement(None)                # where the launcher puts the lockstep SITL
    ceil_struct = ceiling(ceiling_seconds, pin=pin, codec="struct", spin_us=spin_us)
    run = _sitl_run("eight", seconds, None)
    steps = run["samples"] / run["wall_s"]
    core_s = core_seconds_per_sample(control_rate, seconds)
    floor = 1.0 / (core_s + 1.0 / ceil_struct)
    rt = _sitl_run("hover", rt_seconds, 1.0)
    late = rt["lateness_s"] * 1e3
    out = {"control_rate_hz": control_rate, "physics_rate_hz": physics_rate, "steps_per_s": steps,
           "real_time_factor": steps / control_rate, "ceiling_steps_per_s": ceil,
           "ratio_to_ceiling": steps / ceil, "ceiling_unpinned_steps_per_s": ceil_unpinned,
           "ceiling_struct_steps_per_s": ceil_struct, "ratio_to_struct_ceiling": steps / ceil_struct,
           "core_us_per_sample": core_s * 1e6, "exchange_us": 1e6 / ceil_struct, "floor_steps_per_s": floor,
           "ratio_to_floor": steps / floor, "lockstep_pinned": pin, "lockstep_spin_us": spin_us,
           "lateness_p50_ms": float(np.percentile(late, 50)),
           "lateness_p99_ms": float(np.percentile(late, 99)), "lockstep_sim_s": seconds,
           "lockstep_resends": run["resends"], "realtime_sim_s": rt_seconds}
    if profile:
        prof = _sitl_run("eight", seconds, None, profile=True)
        out["profile"] = {"steps_per_s": prof["samples"] / prof["wall_s"], "flight_stack_us": prof["flight_stack"],
                          "physics_us": prof["physics"]}
    return out

