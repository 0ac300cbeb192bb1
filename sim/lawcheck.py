"""Your own control law: the template ``tiltsitl controller new`` writes, and the contract
``tiltsitl controller check`` runs on a law (design-time tooling: it composes the flight stack's
law with the belief airframe only, and times the law's calls with the thread's CPU clock, so
that another process's load does not count against the law; no flight logic reads a clock).

The contract (``autopilot.control.registry``), checked on one airframe:

1. **trim**: at the hover trim, with zero error (the setpoint is the state), the law asks for
   the trim wrench (the allocation's ``trim.wrench``: the weight, no moment), within
   ``1e-6 m g`` of force and ``1e-6 m g l`` of torque (l the longest rotor arm);
2. **bounded**: over 10,000 random states and setpoints (seeded) every output is finite and
   below ``50 m g`` of force and ``50 m g l`` of torque;
3. **deterministic**: two instances fed the same 500 inputs give the same outputs, bit for bit;
4. **reset**: the instance after ``reset()`` gives those outputs again;
5. **parameters**: each declared default equals the constructor's own default (where it has
   one), and the law builds with every parameter at its minimum and at its maximum;
6. **time**: the median and 99th percentile of a call against the 250 Hz loop's 4 ms (a law
   that takes more than a quarter of it fails: the estimator, the modes and the allocation
   need the rest).
"""

from __future__ import annotations

import inspect
import math
import re
import time
from dataclasses import dataclass, field

import numpy as np

from autopilot.allocation import Allocator
from autopilot.control.registry import LAW_BUDGET_SHARE, LawError, LawInfo
from autopilot.messages import ActuatorSetpoint, Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import euler_to_quat, euler_to_rot

LOOP_HZ = 250.0                  #: the SITL's control rate: its budget per tick is 4 ms
BUDGET_SHARE = LAW_BUDGET_SHARE  #: of a tick a law may take
N_RANDOM = 10_000
N_REPEAT = 500
BOUND = 50.0                     #: force bound in m g, torque bound in m g l


TEMPLATE = '''"""{title}: a PD pose law on the wrench interface (written by `tiltsitl controller new {name}`).

A control law is a class with a declaration (@control_law: its name, a one-line description,
what it needs, its parameters) and two methods: reset() and update(state, setpoint) -> a wrench
request. tiltsitl flies it wherever a controller is chosen:

    tiltsitl fly eight --controller {path}:{cls}
    tiltsitl controller check {path}:{cls}
    tiltsitl campaign run inertia --controller {path}:{cls}
    tiltsitl run --controller {path}:{cls} --scenario eight --metrics
    tiltsitl analyze margins --controller {path}:{cls}

Frames: world NED, body FRD; SI units, radians. The state is the estimate (or the truth) at
simulation time state.t; never read the wall clock, never draw unseeded random numbers.
"""

import numpy as np

from autopilot.control import Param, control_law
from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import vee


@control_law(
    "{name}", "PD pose law on the wrench interface (from the tiltsitl template)",
    parameters=[
        # served over MAVLink PARAM while this law flies; --param {prefix}_KP=6 sets one at start
        Param("{prefix}_KP", 4.0, 0.0, 100.0, "1/s^2", "position gain", option="kp"),
        Param("{prefix}_KD", 4.0, 0.0, 100.0, "1/s", "velocity gain", option="kd"),
        Param("{prefix}_KR", 25.0, 0.0, 1000.0, "1/s^2", "attitude gain (times the inertia)", option="kr"),
        Param("{prefix}_KW", 10.0, 0.0, 1000.0, "1/s", "rate gain (times the inertia)", option="kw"),
    ],
    full_actuation=True,      # it asks for any force in the body frame: a tilt-rotor with rank 6
)
class {cls}:
    def __init__(self, airframe, kp=4.0, kd=4.0, kr=25.0, kw=10.0):
        self.mass = airframe.mass_kg                      # the *belief* airframe's
        self.g = airframe.gravity_m_s2
        self.inertia = np.array(airframe.inertia_kg_m2)
        self.kp, self.kd = kp, kd
        self.kr, self.kw = self.inertia * kr, self.inertia * kw

    def reset(self):
        pass                                              # no integrator, no filter: nothing to clear

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        r = state.rotation                                # body FRD -> world NED
        # position: a PD plus the reference acceleration, less gravity (NED: +z is down)
        acc = sp.acceleration + self.kp * (sp.position - state.position) + self.kd * (sp.velocity - state.velocity)
        force = self.mass * (r.T @ (acc - np.array([0.0, 0.0, self.g])))      # body frame, N
        # attitude: the rotation-matrix error and the rate error, plus the gyroscopic term
        e_r = 0.5 * vee(sp.rotation.T @ r - r.T @ sp.rotation)
        w = state.angular_velocity
        e_w = w - r.T @ sp.rotation @ sp.angular_velocity
        torque = -self.kr @ e_r - self.kw @ e_w + np.cross(w, self.inertia @ w)   # body frame, N m
        return WrenchSetpoint(t=state.t, force=force, torque=torque)
'''


def template(name: str, path: str) -> tuple[str, str]:
    """(the class name, the file's text) of the template law ``name`` written at ``path``."""
    cls = "".join(part.capitalize() for part in re.split(r"[-_]", name) if part) or "MyLaw"
    if not cls[0].isalpha():
        cls = "Law" + cls
    prefix = re.sub(r"[^A-Z0-9]", "", name.upper())[:6] or "LAW"
    if not prefix[0].isalpha():
        prefix = "L" + prefix[:5]
    title = cls
    return cls, TEMPLATE.format(name=name, cls=cls, prefix=prefix, path=path, title=title)


@dataclass
class Check:
    name: str
    ok: bool
    detail: str

    def as_dict(self) -> dict:
        return {"check": self.name, "ok": self.ok, "detail": self.detail}


@dataclass
class Report:
    law: LawInfo
    airframe: str
    checks: list[Check] = field(default_factory=list)
    call_us_median: float = math.nan
    call_us_p99: float = math.nan

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def as_dict(self) -> dict:
        return {"law": self.law.name, "source": self.law.source.as_dict(), "airframe": self.airframe, "ok": self.ok,
                "checks": [c.as_dict() for c in self.checks], "call_us_median": self.call_us_median,
                "call_us_p99": self.call_us_p99}


def _wrench(command, alloc) -> np.ndarray:
    """The wrench a law's command asks for (an actuator-level command: what those actuators make)."""
    if isinstance(command, WrenchSetpoint):
        return np.asarray(command.vector, dtype=float)
    if isinstance(command, ActuatorSetpoint):
        return alloc.wrench_from_actuators(command.rotor_speed_rad_s, command.tilt_rad)
    raise LawError(f"update returned {type(command).__name__}, not a WrenchSetpoint or an ActuatorSetpoint")


def _random_inputs(rng: np.random.Generator, n: int, dt: float):
    """n (state, setpoint) pairs about hover: positions within 5 m of the setpoint, speeds to
    3 m/s, roll and pitch to 45 deg, any yaw, rates to 2 rad/s; time advancing by ``dt``."""
    out = []
    for k in range(n):
        t = (k + 1) * dt
        att = rng.uniform([-0.8, -0.8, -math.pi], [0.8, 0.8, math.pi])
        q = euler_to_quat(*att)
        sp_att = rng.uniform([-0.4, -0.4, -math.pi], [0.4, 0.4, math.pi])
        state = VehicleState(t=t, position=rng.uniform(-5, 5, 3) + np.array([0.0, 0.0, -2.5]),
                             velocity=rng.uniform(-3, 3, 3), quaternion=q, angular_velocity=rng.uniform(-2, 2, 3),
                             acceleration=rng.uniform(-3, 3, 3), angular_acceleration=rng.uniform(-3, 3, 3))
        sp = Setpoint(t=t, position=np.array([0.0, 0.0, -2.5]) + rng.uniform(-1, 1, 3),
                      rotation=euler_to_rot(*sp_att), velocity=rng.uniform(-1, 1, 3),
                      acceleration=rng.uniform(-1, 1, 3))
        out.append((state, sp))
    return out


def check_law(law: LawInfo, airframe, seed: int = 0, n_random: int = N_RANDOM) -> Report:
    """Run the contract (see the module docstring) on ``law`` for the belief ``airframe``; a law
    that cannot be built fails the first check (the rest are skipped)."""
    rep = Report(law, airframe.name)
    alloc = Allocator(airframe)
    dt = 1.0 / LOOP_HZ
    try:
        ctrl = law.make(airframe, alloc, LOOP_HZ)
    except LawError as exc:
        rep.checks.append(Check("builds", False, str(exc)))
        return rep
    rep.checks.append(Check("builds", True, f"for {airframe.name} at {LOOP_HZ:g} Hz"))
    mg = airframe.mass_kg * airframe.gravity_m_s2
    arm = max(float(np.linalg.norm(r.position_m)) for r in airframe.rotors)
    # 1. the trim
    hover = VehicleState(t=dt, position=np.array([0.0, 0.0, -2.5]), velocity=np.zeros(3),
                         quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3),
                         acceleration=np.zeros(3), angular_acceleration=np.zeros(3))
    try:
        w = _wrench(ctrl.update(hover, Setpoint(t=dt, position=hover.position)), alloc)
        err_f = float(np.abs(w[:3] - alloc.trim.wrench[:3]).max())
        err_t = float(np.abs(w[3:] - alloc.trim.wrench[3:]).max())
        ok = err_f <= 1e-6 * mg and err_t <= 1e-6 * mg * arm
        rep.checks.append(Check("trim", ok, f"zero error at hover asks {np.array2string(w, precision=4)}; the trim "
                                f"wrench is {np.array2string(alloc.trim.wrench, precision=4)} (off by {err_f:.2e} N, "
                                f"{err_t:.2e} N m)"))
    except Exception as exc:        # noqa: BLE001 - a user's law: its error is the finding
        rep.checks.append(Check("trim", False, f"update raised {type(exc).__name__}: {exc}"))
    inputs = _random_inputs(np.random.default_rng(seed), n_random, dt)
    rep.checks.extend(_check_random(rep, ctrl, inputs, alloc, mg, arm))
    rep.checks.extend(_check_repeat(law, airframe, alloc, inputs))
    rep.checks.append(_check_parameters(law, airframe, alloc))
    return rep


def _check_random(rep: Report, ctrl, inputs, alloc, mg: float, arm: float) -> list[Check]:
    """2. finite and bounded over the random inputs, 6. timed (into ``rep``'s call figures)."""
    out = []
    ctrl.reset()
    worst_f = worst_t = 0.0
    bad = None
    times = np.empty(len(inputs))
    for k, (state, sp) in enumerate(inputs):
        t0 = time.thread_time()            # the law's CPU: not the time another process took
        try:
            command = ctrl.update(state, sp)
        except Exception as exc:    # noqa: BLE001
            bad = f"call {k}: update raised {type(exc).__name__}: {exc}"
            break
        times[k] = time.thread_time() - t0
        try:
            w = _wrench(command, alloc)
        except Exception as exc:    # noqa: BLE001
            bad = f"call {k}: {exc}"
            break
        if not np.all(np.isfinite(w)):
            bad = f"call {k}: a non-finite output {w}"
            break
        worst_f = max(worst_f, float(np.linalg.norm(w[:3])))
        worst_t = max(worst_t, float(np.linalg.norm(w[3:])))
    if bad is None:
        ok = worst_f <= BOUND * mg and worst_t <= BOUND * mg * arm
        out.append(Check("bounded", ok, f"{len(inputs)} random states: largest force {worst_f:.2f} N (bound "
                                f"{BOUND * mg:.1f}), torque {worst_t:.3f} N m (bound {BOUND * mg * arm:.2f})"))
        rep.call_us_median = float(np.median(times) * 1e6)
        rep.call_us_p99 = float(np.percentile(times, 99) * 1e6)
        budget = 1e6 / LOOP_HZ
        out.append(Check("time", rep.call_us_p99 <= BUDGET_SHARE * budget,
                                f"{rep.call_us_median:.1f} us median, {rep.call_us_p99:.1f} us p99 per call: "
                                f"{100 * rep.call_us_p99 / budget:.1f} % of the {LOOP_HZ:g} Hz loop's {budget:.0f} us "
                                f"(at most {100 * BUDGET_SHARE:.0f} %)"))
    else:
        out.append(Check("bounded", False, bad))
    return out


def _check_repeat(law: LawInfo, airframe, alloc, inputs) -> list[Check]:
    """3. deterministic, 4. reset."""
    out = []
    few = inputs[:N_REPEAT]
    try:
        a = _outputs(law.make(airframe, alloc, LOOP_HZ), few, alloc)
        b = _outputs(law.make(airframe, alloc, LOOP_HZ), few, alloc)
        out.append(Check("deterministic", bool(np.array_equal(a, b, equal_nan=True)),
                                f"two instances, the same {len(few)} inputs: "
                                + ("the same outputs" if np.array_equal(a, b, equal_nan=True) else
                                   f"outputs differ by up to {np.nanmax(np.abs(a - b)):.3g}")))
        c = law.make(airframe, alloc, LOOP_HZ)
        _outputs(c, inputs[N_REPEAT:2 * N_REPEAT] or few, alloc)
        c.reset()
        r = _outputs(c, few, alloc)
        same = bool(np.array_equal(a, r, equal_nan=True))
        out.append(Check("reset", same, "after other inputs and reset(), the same outputs again" if same else
                                f"after reset() the outputs differ by up to {np.nanmax(np.abs(a - r)):.3g}: reset() "
                                "does not clear all of the law's state"))
    except Exception as exc:        # noqa: BLE001
        out.append(Check("deterministic", False, f"{type(exc).__name__}: {exc}"))
    return out


def _outputs(ctrl, inputs, alloc) -> np.ndarray:
    return np.array([_wrench(ctrl.update(s, sp), alloc) for s, sp in inputs])


def _check_parameters(law: LawInfo, airframe, alloc) -> Check:
    if not law.parameters:
        return Check("parameters", True, "declares none")
    defaults = {}
    for c in reversed(law.cls.__mro__):
        if "__init__" in c.__dict__:
            try:
                for k, p in inspect.signature(c.__init__).parameters.items():
                    if p.default is not inspect.Parameter.empty:
                        defaults[k] = p.default
            except (TypeError, ValueError):
                pass
    problems = []
    for s in law.parameters:
        if s.field in defaults:
            d = defaults[s.field]
            d = d[s.index] if s.index is not None and isinstance(d, (tuple, list)) else d
            if isinstance(d, (int, float)) and not math.isclose(float(d), s.default, rel_tol=1e-12, abs_tol=1e-15):
                problems.append(f"{s.name} declares {s.default:g}, the constructor's {s.field} defaults to {d!r}")
    for end in ("min", "max"):
        opts = law.options()
        for s in law.parameters:
            v = getattr(s, end)
            v = int(v) if s.type == "int" else v
            if s.index is None:
                opts[s.field] = v
            else:
                lst = list(opts[s.field])
                lst[s.index] = v
                opts[s.field] = tuple(lst)
        try:
            law.make(airframe, alloc, LOOP_HZ, **opts)
        except LawError as exc:
            problems.append(f"every parameter at its {end}imum: {exc}")
    names = ", ".join(f"{s.name} [{s.min:g}, {s.max:g}] {s.unit}".rstrip() for s in law.parameters)
    return Check("parameters", not problems,
                 "; ".join(problems) if problems else f"{len(law.parameters)} valid: {names}")
