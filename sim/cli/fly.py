"""``tiltsitl fly SCENARIO`` and ``tiltsitl results``: in-process flights (``sim.inprocess``)."""

from __future__ import annotations

import argparse

from params.cli import emit_json
from params.errors import BadInput


def cmd_fly(args: argparse.Namespace) -> int:
    from sim.inprocess.fly import fly_scenario
    from sim.inprocess.metrics import describe_verdict

    if args.seed is not None and args.noise is None:
        raise BadInput("--seed seeds the --noise generator: give --noise thesis too")
    gyro = None if args.gyroscopic is None else args.gyroscopic == "on"
    args.seed = 0 if args.seed is None else args.seed
    if args.fault_unaware and not args.fault:
        raise BadInput("--fault-unaware is about the --fault given: give a --fault too")
    alloc, law_opts = split_parameters(args.controller, args.param)
    res, log = fly_scenario(args.scenario, args.airframe, args.controller, args.noise, args.seed, gyro,
                            faults=args.fault, fault_aware=not args.fault_unaware,
                            allocation=allocation_config(alloc), law_options=law_opts)
    print(f"{res['scenario']} on {res['airframe']} with {res['controller']}"
          f"{' (noise: ' + args.noise + f', seed {args.seed})' if args.noise else ''}: "
          f"{describe_verdict(res)}")
    if log.law_fault is not None:
        print(f"  the flight ended: {log.law_fault.describe()}")
    for t, fault, said in log.faults:
        print(f"  t = {t:.2f} s: {fault.describe()}: "
              + (said if said else "the allocation is not told (--fault-unaware)"))
    print(f"  position error max {res['pos_err_max_m']:.4f} m, rms {res['pos_err_rms_m']:.4f} m, "
          f"final {res['final_pos_err_m']:.4f} m")
    print(f"  attitude error max {res['att_err_max_deg']:.3f} deg, rms {res['att_err_rms_deg']:.3f} deg, "
          f"final {res['final_att_err_deg']:.3f} deg")
    print(f"  tilt max {res['tilt_max_deg']:.2f} deg, rotor speeds {res['rotor_speed_min_rad_s']:.1f}.."
          f"{res['rotor_speed_max_rad_s']:.1f} rad/s, throttle saturated: {res['throttle_saturated']}")
    if log.faults:
        print(f"  from the first fault (t = {res['fault_t_s']:.2f} s): position error max "
              f"{res['pos_err_after_fault_max_m']:.4f} m, rms {res['pos_err_after_fault_rms_m']:.4f} m; attitude "
              f"error max {res['att_err_after_fault_max_deg']:.3f} deg, "
              f"rms {res['att_err_after_fault_rms_deg']:.3f} deg")
    print(f"  {res['sim_time_s']:.0f} s simulated in {res['wall_time_s']:.2f} s wall")
    emit_json(args, res)
    if args.plot:
        from sim.inprocess.plot import plot_flight

        plot_flight(log, args.plot, f"{res['scenario']}: {res['airframe']}, {res['controller']}")
        print(f"wrote {args.plot}")
    return 0 if res["stable"] else 1


def split_parameters(controller: str, params) -> tuple[list, dict]:
    """``--param NAME=VALUE`` pairs of an in-process flight: (the allocation's pairs, the law's
    constructor options), each value checked against its declaration; BadInput for a name
    that is neither an allocation parameter nor one the law declares."""
    from autopilot.control import load_law
    from params.parameters import load_parameter_specs

    law = load_law(controller)
    alloc_names = {s.name for s in load_parameter_specs()["allocation"]}
    mine = {s.name: s for s in law.parameters}
    alloc, values = [], {}
    for name, value in params:
        if name in alloc_names:
            alloc.append((name, value))
        elif name in mine:
            values[name] = mine[name].check(value)
        else:
            raise BadInput(f"--param {name}: not an allocation parameter nor one of law {law.name!r} "
                             f"({', '.join(mine) or 'it declares none'})")
    opts: dict = {}
    for s in law.parameters:
        if s.name in values:
            v = int(values[s.name]) if s.type == "int" else values[s.name]
            if s.index is None:
                opts[s.field] = v
            else:
                cur = list(opts.get(s.field) or law.options()[s.field])
                cur[s.index] = v
                opts[s.field] = tuple(cur)
    return alloc, opts


def allocation_config(params):
    """An ``AllocationConfig`` of ``--param CA_NAME=VALUE`` pairs (None: the default)."""
    if not params:
        return None
    from autopilot.allocation import AllocationConfig
    from params.parameters import load_parameter_specs

    fields = {s.name: s for s in load_parameter_specs()["allocation"]}
    kw = {}
    for name, value in params:
        spec = fields[name]
        kw[spec.field] = int(value) if spec.type == "int" else float(value)
    return AllocationConfig(**kw)


def cmd_results(args: argparse.Namespace) -> int:
    from sim.inprocess.fly import fly_scenario
    from sim.inprocess.results import NOISE_LAWS, TANDEM, TILTARM_LAWS, TILTARM_SCENARIOS, build_results
    from sim.progress import Progress

    total = len(TILTARM_LAWS) * len(TILTARM_SCENARIOS) + len(NOISE_LAWS) + sum(len(s) for _, s in TANDEM)
    with Progress("results", total, "flight") as bar:
        def fly(*a):
            try:
                return fly_scenario(*a)
            finally:
                bar.update()
        text = build_results(fly)
    if args.output:
        from params.files import atomic_write

        atomic_write(args.output, lambda fh: fh.write(text))
        print(f"wrote {args.output}")
    else:
        print(text)
    return 0
