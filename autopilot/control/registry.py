"""Control laws as plug-ins: what a law declares beside its class, and the one registry that finds it.

A law is a class decorated with :func:`control_law`, which records its *declaration* beside it:
its name, a one-line description, its :class:`Capabilities` and its parameters (:class:`Param`:
name, default, range, unit, description). Everything else asks the declaration: the MAVLink
PARAM table and ``--param NAME=VALUE`` (``autopilot.parameters``), the command lines' choices and
help, ``docs/cli.md``, the campaigns' ``laws`` and the linear analysis. The shipped laws are
found exactly as a user's are.

What ``--controller`` takes (a *law spec*, :func:`load_law`):

- a registered name: a shipped law (:data:`BUILTIN_LAWS`, their registry lines) or one of an
  installed package's (entry-point group :data:`ENTRY_POINT_GROUP`, ``name = "pkg.mod:Class"``);
- ``FILE.py:Class``: a Python file anywhere (loaded as its own module; its SHA-256 is kept, see
  :class:`LawSource`, so a run folder or a campaign's results say which code flew);
- ``package.module:Class``: an importable module.

The contract a law keeps (:class:`ControlLaw`, checked at load by :func:`law_info` and at run
time by ``tiltsitl controller check``): ``reset()`` clears its state; ``update(state, setpoint)``
returns a ``WrenchSetpoint`` (body-FRD force N and torque N m) or, for an actuator-level law, an
``ActuatorSetpoint`` (rotor speeds rad/s and tilts rad); it reads time only from its arguments
(simulation time). A law that declares ``allocation_feedback`` also has
``allocation_feedback(allocation)``: the core hands it the previous tick's allocation (its
saturation flags: conditional integration, no wind-up).

The construction (:attr:`Declaration.build`): ``cls(airframe, **options)`` by default, with the
*belief* airframe and every declared parameter's value as a keyword (its ``option``); a law that
needs more (the allocator, the loop's rate) declares its own ``build(cls, context, **options)``
with the :class:`LawContext`.
"""

from __future__ import annotations

import inspect
import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, NamedTuple, Protocol, Sequence

from autopilot.plugins import PluginError, Source, is_path_spec, is_user_module, load_module, split_spec, where
from params.errors import BadInput
from params.parameters import ParameterError, ParamSpec, make_spec

#: the entry-point group of installed packages' laws (``importlib.metadata``)
ENTRY_POINT_GROUP = "tiltsitl.controllers"

#: the registry lines of the shipped laws: each a ``module:Class`` spec, loaded by the same
#: :func:`load_law` as a user's; the order is the command lines' order
BUILTIN_LAWS: tuple[str, ...] = (
    "autopilot.control.geometric:Geometric",
    "autopilot.control.geometric:GeometricIntegral",
    "autopilot.control.geometric_cone:GeometricCone",
    "autopilot.control.fl_dynext:FeedbackLinearizationDynExt",
    "autopilot.control.fl:FeedbackLinearization",
    "autopilot.control.loopshaping:LoopShaping",
    "autopilot.control.geometric_quad:GeometricQuad",
    "autopilot.control.hover_hold:HoverHold",
)


#: the share of a control period a law's call may take (the estimator, the modes, the allocation
#: and the links need the rest): ``tiltsitl controller check`` fails a slower law, the SITL counts
#: the calls over it (``autopilot.mavlink.shell.LawBudget``)
LAW_BUDGET_SHARE = 0.25


class LawError(BadInput):
    """A law that cannot be loaded or built: a missing file, an import error (with the file and
    line), no such class, a class without the contract's methods or with a bad declaration, an
    unknown name, a law that cannot fly the airframe."""


@dataclass(frozen=True)
class Capabilities:
    """What a law needs of the loop that flies it (the core and the tools ask these, never a
    law's name)."""

    full_actuation: bool = False       #: needs a full 6-axis wrench (effectiveness rank 6)
    allocation_feedback: bool = False  #: wants the previous tick's allocation (``allocation_feedback``)
    airborne_start: bool = False       #: needs a scenario that starts in the air
    reads_accelerations: bool = False  #: feeds back the state's linear and angular accelerations
    rate_hz: float | None = None       #: the one control rate it runs at (None: any)
    hover_fallback: bool = False       #: a hover law the SITL may fall back to when a law faults

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class Param:
    """One parameter a law declares: served over MAVLink PARAM (name <= 16 characters, PX4
    style ``MY_KP``), set by ``--param NAME=VALUE``, a campaign's ``params``; its value reaches
    the law's constructor as the keyword ``option`` (element ``index`` of a tuple option)."""

    name: str
    default: float
    min: float
    max: float
    unit: str = ""
    description: str = ""
    option: str | None = None          #: the constructor keyword (default: ``name.lower()``)
    index: int | None = None           #: element of a tuple option
    type: str = "float"                #: "float" or "int"


class LawContext(NamedTuple):
    """What a law's ``build`` is given beside its options."""

    airframe: Any          #: the *belief* airframe (``params.Airframe``)
    allocator: Any         #: its allocation (``autopilot.allocation.Allocator``)
    rate_hz: float         #: the control rate it is stepped at


def _default_build(cls, ctx: LawContext, **options):
    return cls(ctx.airframe, **options)


@dataclass(frozen=True)
class Declaration:
    """A law's declaration, as :func:`control_law` records it on the class (``cls.LAW``)."""

    name: str
    description: str
    capabilities: Capabilities
    parameters: tuple[ParamSpec, ...]
    build: Callable[..., Any] = _default_build


class ControlLaw(Protocol):
    """What the flight core needs of a controller (see the module docstring)."""

    LAW: ClassVar[Declaration]

    def reset(self) -> None: ...

    def update(self, state, sp): ...


_NAME = r"[a-z][a-z0-9_-]{0,31}"


def control_law(name: str, description: str, *, parameters: Sequence[Param] = (), full_actuation: bool = False,
                allocation_feedback: bool = False, airborne_start: bool = False, reads_accelerations: bool = False,
                rate_hz: float | None = None, hover_fallback: bool = False,
                build: Callable[..., Any] | None = None):
    """Class decorator: declare a control law beside its class (see the module docstring).

    ``name``: lower case, digits, ``-`` or ``_`` (up to 32); ``description``: one line;
    ``parameters``: its :class:`Param` declarations; the capability flags as in
    :class:`Capabilities`; ``build(cls, context, **options)``: how to construct it when
    ``cls(airframe, **options)`` is not enough. LawError for a bad declaration."""
    import re

    where = f"control law {name!r}"
    if not isinstance(name, str) or not re.fullmatch(_NAME, name):
        raise LawError(f"{where}: a law's name is 1-32 characters: lower case letters, digits, '-' or '_', "
                       "starting with a letter")
    if not isinstance(description, str) or not description.strip() or "\n" in description:
        raise LawError(f"{where}: the description must be one non-empty line")
    if rate_hz is not None and not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise LawError(f"{where}: rate_hz must be a positive number of Hz or None, got {rate_hz!r}")
    specs = tuple(_param_spec(name, p) for p in parameters)
    seen: dict[str, str] = {}
    for s in specs:
        if s.name in seen:
            raise LawError(f"{where}: parameter {s.name} is declared twice")
        seen[s.name] = s.name
    caps = Capabilities(bool(full_actuation), bool(allocation_feedback), bool(airborne_start),
                        bool(reads_accelerations), None if rate_hz is None else float(rate_hz), bool(hover_fallback))
    decl = Declaration(name, description.strip(), caps, specs, build or _default_build)

    def decorate(cls):
        if not inspect.isclass(cls):
            raise LawError(f"{where}: @control_law decorates a class, not {cls!r}")
        cls.LAW = decl
        return cls
    return decorate


def _param_spec(law: str, p) -> ParamSpec:
    if not isinstance(p, Param):
        raise LawError(f"control law {law!r}: parameters are Param(...) declarations, got {p!r}")
    option = p.option if p.option is not None else p.name.lower() if isinstance(p.name, str) else ""
    target = f"controller.{option}" + ("" if p.index is None else f"[{p.index}]")
    try:
        return make_spec(f"control law {law!r}: parameter {p.name}", f"controller.{law}", p.name,
                         {"target": target, "type": p.type, "default": p.default, "min": p.min, "max": p.max,
                          "unit": p.unit, "description": p.description})
    except ParameterError as exc:
        raise LawError(str(exc)) from None


#: where a law came from (``autopilot.plugins.Source``)
LawSource = Source


@dataclass(frozen=True, eq=False)
class LawInfo:
    """A loaded law: its class, its declaration and where it came from."""

    cls: type
    declaration: Declaration
    source: LawSource

    @property
    def name(self) -> str:
        return self.declaration.name

    @property
    def description(self) -> str:
        return self.declaration.description

    @property
    def capabilities(self) -> Capabilities:
        return self.declaration.capabilities

    @property
    def parameters(self) -> tuple[ParamSpec, ...]:
        return self.declaration.parameters

    @property
    def spec(self) -> str:
        """The spec that loads this law again (a name for a registered law, else the file's or
        module's ``X:Class``)."""
        return self.source.spec

    def options(self, **overrides) -> dict:
        """The constructor options: every declared parameter at its default (tuple options
        assembled from their elements), then ``overrides``."""
        opts: dict = {}
        for s in self.parameters:
            v = int(s.default) if s.type == "int" else s.default
            if s.index is None:
                opts[s.field] = v
            else:
                lst = opts.setdefault(s.field, [])
                while len(lst) <= s.index:
                    lst.append(math.nan)
                lst[s.index] = v
        opts = {k: tuple(v) if isinstance(v, list) else v for k, v in opts.items()}
        opts.update(overrides)
        return opts

    def check_fits(self, airframe, allocator, rate_hz: float | None = None) -> None:
        """LawError when this law cannot fly ``airframe`` (full actuation) or at ``rate_hz``."""
        caps = self.capabilities
        if caps.full_actuation and allocator.rank < 6:
            raise LawError(f"controller {self.name!r} needs a fully actuated airframe (a full 6-axis wrench); "
                           f"{airframe.name!r} has effectiveness rank {allocator.rank}")
        if rate_hz is not None and caps.rate_hz is not None and abs(rate_hz - caps.rate_hz) > 1e-9:
            raise LawError(f"controller {self.name!r} runs at {caps.rate_hz:g} Hz only, not {rate_hz:g} Hz "
                           f"(give --rate {caps.rate_hz:g})")

    def make(self, airframe, allocator, rate_hz: float | None = None, **options):
        """Build the law for ``airframe`` (its declared defaults, then ``options``), stepped at
        ``rate_hz`` (default: its fixed rate, else 100 Hz, the thesis' control rate). LawError
        when it cannot fly the airframe or an option is not one of its parameters' (a law
        whose constructor takes ``**options`` accepts any)."""
        self.check_fits(airframe, allocator, rate_hz)
        rate = rate_hz if rate_hz is not None else self.capabilities.rate_hz or 100.0
        opts = self.options(**options)
        declared = {s.field for s in self.parameters}
        extra = sorted(set(options) - declared)
        if extra and not _takes_any(self.cls):
            raise LawError(f"controller {self.name!r} does not take options {extra} (its parameters: "
                           f"{', '.join(s.name for s in self.parameters) or 'none'})")
        ctx = LawContext(airframe, allocator, float(rate))
        try:
            return self.declaration.build(self.cls, ctx, **opts)
        except LawError:
            raise
        except Exception as exc:        # noqa: BLE001 - a law's constructor (a user's too): one line, its place
            raise LawError(f"controller {self.name!r} cannot be built for {airframe.name!r}: {where(exc)}") from None

    def describe(self) -> str:
        return f"{self.name}: {self.description}"


def _takes_any(cls) -> bool:
    try:
        params = inspect.signature(cls.__init__).parameters
    except (TypeError, ValueError):
        return False
    return any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def law_info(cls, source: LawSource) -> LawInfo:
    """The declaration of ``cls`` checked against the contract; LawError names what is missing."""
    where = source.describe()
    if not inspect.isclass(cls):
        raise LawError(f"{where}: {cls!r} is not a class")
    decl = getattr(cls, "LAW", None)
    if not isinstance(decl, Declaration):
        raise LawError(f"{where}: class {cls.__name__} has no law declaration: decorate it with "
                       "@control_law(name, description, parameters=[...]) (autopilot.control)")
    need = ["reset", "update"] + (["allocation_feedback"] if decl.capabilities.allocation_feedback else [])
    missing = [m for m in need if not callable(getattr(cls, m, None))]
    if missing:
        raise LawError(f"{where}: class {cls.__name__} lacks the method(s) {', '.join(missing)} of the control "
                       "law contract (reset(), update(state, setpoint)"
                       + (", allocation_feedback(allocation) since it declares allocation_feedback" if
                          decl.capabilities.allocation_feedback else "") + ")")
    return LawInfo(cls, decl, source)


# -- loading --------------------------------------------------------------------------------------

_CACHE: dict[tuple, LawInfo] = {}


def load_law(spec: str, text: str | None = None, sha256: str | None = None) -> LawInfo:
    """The law ``spec`` names (see the module docstring); LawError, one line, for anything wrong.

    ``text`` and ``sha256``: the code of a ``FILE.py:Class`` spec as a campaign's plan carries it
    (a worker on another machine loads the same code without the file; a different file of the
    same path is refused)."""
    if not isinstance(spec, str) or not spec.strip():
        raise LawError("a controller is a registered name, FILE.py:Class or package.module:Class; got an empty one")
    spec = spec.strip()
    key = (spec, sha256)
    if key in _CACHE:
        return _CACHE[key]
    if ":" not in spec and not is_path_spec(spec):
        info = registered().get(spec)
        if info is None:
            raise LawError(f"unknown controller {spec!r}; known controllers: {', '.join(registered())} "
                           "(or FILE.py:Class, package.module:Class)")
        return info
    try:
        head, cls_name = split_spec(spec, "controller")
        module, source = load_module(spec, head, "controller", text, sha256)
    except PluginError as exc:
        raise LawError(str(exc)) from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        classes = sorted(n for n, v in vars(module).items() if inspect.isclass(v) and isinstance(
            getattr(v, "LAW", None), Declaration) and v.__module__ == module.__name__)
        raise LawError(f"controller {spec!r}: no class {cls_name} in {source.path or head}"
                       + (f" (its laws: {', '.join(classes)})" if classes else ""))
    info = law_info(cls, source)
    _CACHE[key] = info
    return info


_REGISTERED: dict[str, LawInfo] | None = None


def registered() -> dict[str, LawInfo]:
    """The laws known by name: the shipped ones (:data:`BUILTIN_LAWS`), then those of installed
    packages (entry points of :data:`ENTRY_POINT_GROUP`), each loaded and checked. LawError for a
    broken entry point or a name declared twice."""
    global _REGISTERED
    if _REGISTERED is not None:
        return _REGISTERED
    out: dict[str, LawInfo] = {}
    for spec in BUILTIN_LAWS:
        info = load_law(spec)
        _add(out, LawInfo(info.cls, info.declaration, LawSource("builtin", info.name)), spec)
    for ep in _entry_points():
        try:
            cls = ep.load()
        except Exception as exc:        # noqa: BLE001 - an installed package's error, one line
            raise LawError(f"entry point {ep.name} = {ep.value} ({ENTRY_POINT_GROUP}): {where(exc)}") from None
        info = law_info(cls, LawSource("entry point", ep.name))
        if info.name != ep.name:
            raise LawError(f"entry point {ep.name} = {ep.value}: the class declares the name {info.name!r}")
        _add(out, info, ep.value)
    _REGISTERED = out
    return out


def _add(out: dict, info: LawInfo, origin: str) -> None:
    if info.name in out:
        raise LawError(f"controller {info.name!r} is registered twice ({out[info.name].source.describe()} and "
                       f"{origin})")
    out[info.name] = info


def _entry_points():
    from importlib.metadata import entry_points

    return list(entry_points(group=ENTRY_POINT_GROUP))


def refresh() -> None:
    """Forget the registered laws (a test that installs an entry point, or a package installed
    while the process runs)."""
    global _REGISTERED
    _REGISTERED = None


def make_controller(spec: str, airframe, allocator, rate_hz: float | None = None, **options):
    """Build the law ``spec`` (a name, ``FILE.py:Class`` or ``package.module:Class``) for the
    belief ``airframe``; LawError (a BadInput) for a bad spec or a pair that cannot work."""
    return load_law(spec).make(airframe, allocator, rate_hz, **options)


def hover_fallback(airframe, allocator) -> LawInfo:
    """The registered law that declares ``hover_fallback`` and fits ``airframe``: one that needs
    full actuation first (it uses every axis the airframe has), else the first that fits."""
    laws = sorted(registered().values(), key=lambda i: not i.capabilities.full_actuation)
    for info in laws:
        if info.capabilities.hover_fallback:
            try:
                info.check_fits(airframe, allocator)
            except LawError:
                continue
            return info
    raise LawError(f"no registered hover law fits {airframe.name!r}")


# -- a law that fails in flight ---------------------------------------------------------------------

class LawFault(NamedTuple):
    """A law that raised, or returned what cannot be flown, at ``t_s`` of simulation time."""

    t_s: float
    law: str               #: the law's name
    reason: str            #: ``Type: message``, or what was wrong with its output
    where: str             #: ``file:line`` in the law's code (its ``update`` for a bad output)

    def describe(self) -> str:
        return f"controller {self.law!r} failed at t = {self.t_s:.3f} s: {self.reason} ({self.where})"

    def as_dict(self) -> dict:
        return {"t_s": self.t_s, "law": self.law, "reason": self.reason, "where": self.where}


class LawFailure(RuntimeError):
    """Raised by a loop that ends the flight on a law's fault (in process, campaigns)."""

    def __init__(self, fault: LawFault):
        super().__init__(fault.describe())
        self.fault = fault


def law_fault(info: LawInfo, t: float, exc: BaseException | None = None, reason: str | None = None) -> LawFault:
    """The :class:`LawFault` of ``info``'s law at ``t``: of the exception ``exc`` it raised (the
    line is the innermost frame in the law's own file, else the innermost frame), or of a bad
    output (``reason``; the line is its ``update``'s)."""
    law_file = inspect.getsourcefile(info.cls) if not is_user_module(info.cls.__module__) else None
    law_file = law_file or getattr(sys.modules.get(info.cls.__module__), "__file__", None)
    if exc is not None:
        frames = []
        tb = exc.__traceback__
        while tb is not None:
            frames.append((tb.tb_frame.f_code.co_filename, tb.tb_lineno))
            tb = tb.tb_next
        own = [f for f in frames if law_file is not None and f[0] == law_file]
        file, line = (own or frames or [("?", 0)])[-1]
        return LawFault(float(t), info.name, f"{type(exc).__name__}: {exc}", f"{file}:{line}")
    code = getattr(info.cls.update, "__code__", None)
    where = "?" if code is None else f"{code.co_filename}:{code.co_firstlineno}"
    return LawFault(float(t), info.name, reason or "bad output", where)
