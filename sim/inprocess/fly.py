"""One scenario flown in-process: the ``tiltsitl fly`` (and ``tiltsitl results``) flight.

The scenario's reference and disturbances, the chosen flight controller on its belief
airframe, the truth physics of the same airframe, optionally the thesis' Table 4.1 noise on
the fed-back state; the figures are :func:`sim.inprocess.metrics.flight_metrics`.
"""

from __future__ import annotations

import time

import numpy as np

from autopilot.allocation import Allocator
from params import BadInput, load_airframe

#: the figures of a flight, in the order of ``tiltsitl fly --json``
FLY_KEYS = ("scenario", "airframe", "controller", "seed", "verdict", "stable", "pos_err_max_m", "pos_err_rms_m",
            "att_err_max_deg", "att_err_rms_deg", "tilt_max_deg", "rotor_speed_min_rad_s",
            "rotor_speed_max_rad_s", "throttle_saturated", "final_pos_err_m", "final_att_err_deg",
            "sim_time_s", "wall_time_s", "bounds", "exceeded", "lost")

#: the measurement-noise models of the fed-back state
NOISE_MODELS = ("thesis",)


#: the figures a flight with actuator faults adds (``tiltsitl fly --fault``)
FAULT_KEYS = ("fault_t_s", "pos_err_after_fault_max_m", "pos_err_after_fault_rms_m", "att_err_after_fault_max_deg",
              "att_err_after_fault_rms_deg")


def fly_scenario(scenario: str, airframe: str, controller: str, noise: str | None = None,
                 seed: int = 0, gyroscopic: bool | None = None, faults=(), fault_aware: bool = True,
                 allocation=None, law_options: dict | None = None):
    """Fly a scenario in-process; returns (metrics dict with the FLY_KEYS, flight log).

    ``controller``: a law spec (a registered name, ``FILE.py:Class``, ``package.module:Class``);
    ``law_options``: its constructor options (from its declared parameters' ``--param`` values);
    ``faults``: ``params.faults.ActuatorFault`` of the truth (announced when they act; the
    allocation re-solved over what works when ``fault_aware``), adding the FAULT_KEYS;
    ``allocation``: an ``autopilot.allocation.AllocationConfig`` (default: the pseudo-inverse).
    A law that raises or returns what cannot be flown ends the flight: ``LawFailure``."""
    law_options = law_options or {}
    from autopilot.control import LawError, load_law
    from sim.inprocess.harness import fly
    from sim.inprocess.metrics import flight_metrics
    from sim.inprocess.noise import ThesisNoise
    from sim.inprocess.scenarios import build_scenario
    from sim.model import pack_params

    from params.faults import check_faults

    sc = build_scenario(scenario)
    af = load_airframe(airframe)
    faults = check_faults(faults, af)
    al = Allocator(af, allocation)
    law = load_law(controller)
    if law.capabilities.airborne_start and not sc.airborne:
        raise LawError(f"controller {law.name!r} needs an airborne start and scenario {scenario!r} "
                       f"starts on the ground (its integrated actuator states wind up while the "
                       f"ground holds the vehicle; the thesis flies it from hover)")
    ctrl = law.make(af, al, 100.0, **{**law_options, **sc.options_for(law.name)})
    truth = pack_params(af, gyroscopic=gyroscopic)
    sense = None
    if noise is not None:
        if noise not in NOISE_MODELS:
            raise BadInput(f"unknown noise model {noise!r}; known: {', '.join(NOISE_MODELS)}")
        sense = ThesisNoise(np.random.default_rng(seed))
    wall0 = time.perf_counter()
    log = fly(truth, ctrl, al, sc.reference, sc.duration, sc.initial_state(truth, al),
              disturbance=sc.disturbance, sense=sense, faults=faults, fault_aware=fault_aware)
    wall = time.perf_counter() - wall0
    m = flight_metrics(log, sc.ref.bounds, wall)
    m.update(scenario=scenario, airframe=af.name, controller=law.name, seed=seed)
    keys = FLY_KEYS + (FAULT_KEYS if log.faults else ()) + (("law_fault",) if log.law_fault is not None else ())
    return {k: m[k] for k in keys}, log
