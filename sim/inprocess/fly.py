"""One scenario flown in-process: the ``tiltsitl fly`` (and ``tiltsitl results``) flight.

The scenario's reference and disturbances, the chosen flight controller on its belief
airframe, the truth physics of the same airframe, optionally the thesis' Table 4.1 noise on
the fed-back state; the figures are :func:`sim.inprocess.metrics.flight_metrics`.
"""

from __future__ import annotations

import time

import numpy as np

from autopilot.allocation import Allocator
from params import load_airframe

#: the figures of a flight, in the order of ``tiltsitl fly --json``
FLY_KEYS = ("scenario", "airframe", "controller", "seed", "stable", "pos_err_max_m", "pos_err_rms_m",
            "att_err_max_deg", "att_err_rms_deg", "tilt_max_deg", "rotor_speed_min_rad_s",
            "rotor_speed_max_rad_s", "throttle_saturated", "final_pos_err_m", "final_att_err_deg",
            "sim_time_s", "wall_time_s")

#: the measurement-noise models of the fed-back state
NOISE_MODELS = ("thesis",)


def fly_scenario(scenario: str, airframe: str, controller: str, noise: str | None = None,
                 seed: int = 0, gyroscopic: bool | None = None):
    """Fly a scenario in-process; returns (metrics dict with the FLY_KEYS, flight log)."""
    from autopilot.control import make_controller
    from sim.inprocess.harness import fly
    from sim.inprocess.metrics import flight_metrics
    from sim.inprocess.noise import ThesisNoise
    from sim.inprocess.scenarios import build_scenario
    from sim.model import pack_params

    sc = build_scenario(scenario)
    af = load_airframe(airframe)
    al = Allocator(af)
    ctrl = make_controller(controller, af, al, **sc.options_for(controller))
    if getattr(ctrl, "needs_airborne_start", False) and not sc.airborne:
        raise ValueError(f"controller {controller!r} needs an airborne start and scenario {scenario!r} "
                         f"starts on the ground (its integrated actuator states wind up while the "
                         f"ground holds the vehicle; the thesis flies it from hover)")
    truth = pack_params(af, gyroscopic=gyroscopic)
    sense = None
    if noise is not None:
        if noise not in NOISE_MODELS:
            raise ValueError(f"unknown noise model {noise!r}; known: {', '.join(NOISE_MODELS)}")
        sense = ThesisNoise(np.random.default_rng(seed))
    wall0 = time.perf_counter()
    log = fly(truth, ctrl, al, sc.reference, sc.duration, sc.initial_state(truth, al),
              disturbance=sc.disturbance, sense=sense)
    wall = time.perf_counter() - wall0
    m = flight_metrics(log, wall)
    m.update(scenario=scenario, airframe=af.name, controller=controller, seed=seed)
    return {k: m[k] for k in FLY_KEYS}, log
