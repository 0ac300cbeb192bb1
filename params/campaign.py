"""Robustness campaigns as data: the spec format, its validating loader, and thesis Appendix B.

A campaign is many flights of one scenario on one airframe: every law of ``laws`` is flown at
every point of the product of its *dimensions* (and of ``delay_samples``). A spec is a TOML
file; the built-ins live in ``params/campaigns/`` (``inertia``, ``noise``, ``disturbance``,
``montecarlo``), a user's own may be anywhere. This module reads and checks the data only:
whether a law, scenario or airframe exists is for the flight stack's side to say (it knows
them; ``params`` depends on nothing else of the project), and the expansion into flights,
the draws and the seeds are ``sim.campaign.plan``'s.

Top-level keys (``docs/campaigns.md`` has the whole format with examples):

- ``name`` (default: the file's stem), ``description``, ``section`` (the thesis section the
  campaign reproduces, for the summary), ``airframe`` (default ``tiltarm``), ``scenario``,
  ``laws`` (non-empty list), ``feedback`` (``truth``: the true state sampled at the control
  rate, the thesis' ZOH; ``truth+noise``: plus thesis Table 4.1 white noise, as the thesis'
  §4.1; ``estimator``: the flight stack's estimator fed the SITL's sensors), ``rate_hz``
  (control rate = sample rate; default 100 with truth feedback as the thesis, 250 with the
  estimator as the SITL), ``duration_s`` (default: the scenario's), ``seed`` (the root of
  every seed), ``samples`` (N of the random draws), ``delay_samples`` (list of extra control
  delays, in samples; default [0]).
- ``[stable]``: ``pos_err_max_m`` (2), ``att_err_max_deg`` (90), ``final_pos_err_m`` (0.5):
  a flight is stable when its states stay finite and its errors stay below these.
- ``[fixed]``: parameter values applied to every flight (names in :data:`PARAMETERS`, or a
  parameter the campaign's laws declare, upper case like ``GEO_KP``: :func:`law_parameter`; a
  dimension may vary one too).
- ``[[dimensions]]``: ``kind = "sets"`` (``source = "appendix_b"``, ``names``: the thesis'
  Tables B.1-B.3, twenty inertia tensors each), ``"grid"`` (``parameter``, ``values``,
  optional ``labels``), ``"seeds"`` (``n`` replicates that differ only in their seed), or a
  distribution of one parameter drawn ``samples`` times: ``"uniform"`` (``low``, ``high``),
  ``"normal"`` (``mean``, ``std``, optional ``low``/``high`` clip), ``"loguniform"``
  (``low``, ``high`` > 0). ``kind = "faults"``: ``values``, each a fault text
  (``"motor 2 loss 0.3 at 10"``, ``params.faults``), a list of them (faults together), or
  ``"none"``; optional ``labels`` (default: the texts). The physics breaks the actuators and the
  flight stack is told when each acts (``fault_aware`` 1 re-solves its allocation).
- ``[claims]``: per law, the thesis' claim the summary sets beside the measured figures.

Unknown keys, bad distributions and empty sets are a :class:`CampaignSpecError` naming the file
and the key.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from params.errors import BadInput
from params.tables import TomlTable

CAMPAIGN_DIR = Path(__file__).resolve().parent / "campaigns"
INERTIA_FILE = Path(__file__).resolve().parent / "inertia_sets.toml"

FEEDBACKS = ("truth", "truth+noise", "estimator")
SAMPLE_KINDS = ("sets", "seeds")
DISTRIBUTIONS = ("uniform", "normal", "loguniform")
KINDS = ("grid", "faults") + SAMPLE_KINDS + DISTRIBUTIONS
SET_SOURCES = ("appendix_b",)


class CampaignSpecError(BadInput):
    """A bad campaign spec: the message names the file and the key."""


@dataclass(frozen=True)
class ParameterSpec:
    """A flight parameter a campaign may set: default, allowed range, and meaning."""

    name: str
    default: Any
    lo: float
    hi: float
    doc: str
    size: int = 1           #: 1 for a number, 3 for a vector

    def check(self, value: Any, err) -> Any:
        """The value as float (or tuple of floats), or ``err(message)`` raised."""
        rng = f"[{self.lo:g}, {self.hi:g}]"
        if self.size == 1:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not ok or not math.isfinite(value) or not self.lo <= value <= self.hi:
                raise err(f"must be a number in {rng} ({self.doc}), got {value!r}")
            return float(value)
        ok = isinstance(value, list) and len(value) == self.size and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and self.lo <= v <= self.hi
            for v in value)
        if not ok:
            raise err(f"must be a list of {self.size} numbers in {rng} ({self.doc}), got {value!r}")
        return tuple(float(v) for v in value)


def _p(name, default, lo, hi, doc, size=1):
    return ParameterSpec(name, default, lo, hi, doc, size)


#: every parameter a campaign can vary or fix (truth airframe, feedback, disturbances, delay)
PARAMETERS: dict[str, ParameterSpec] = {p.name: p for p in (
    _p("mass_scale", 1.0, 0.2, 5.0, "truth mass / nominal"),
    _p("ixx_kg_m2", None, 1e-6, 100.0, "truth I_xx, kg m^2 (default: the airframe's)"),
    _p("iyy_kg_m2", None, 1e-6, 100.0, "truth I_yy, kg m^2 (default: the airframe's)"),
    _p("izz_kg_m2", None, 1e-6, 100.0, "truth I_zz, kg m^2 (default: the airframe's)"),
    _p("inertia_scale", 1.0, 0.2, 5.0, "truth inertia tensor / nominal (after the I_ii above)"),
    _p("arm_scale", 1.0, 0.5, 2.0, "truth rotor positions / nominal (arm length)"),
    _p("kt_scale", 1.0, 0.2, 5.0, "truth thrust coefficients Kt / nominal"),
    _p("kq_scale", 1.0, 0.2, 5.0, "truth drag coefficients Kq / nominal"),
    _p("motor_tau_scale", 1.0, 0.1, 10.0, "truth motor time constants / nominal"),
    _p("servo_wn_scale", 1.0, 0.2, 5.0, "truth servo natural frequency (complex pole pair) / nominal"),
    _p("servo_zeta_scale", 1.0, 0.2, 5.0, "truth servo damping ratio / nominal (kept below 0.99)"),
    _p("noise_scale", 1.0, 0.0, 100.0, "feedback noise / nominal (Table 4.1, or the SITL's sensors)"),
    _p("force_n", (0.0, 0.0, 0.0), -100.0, 100.0, "constant force on the truth, world NED, N", 3),
    _p("force_from_s", 0.0, 0.0, 1e6, "time the force starts, s"),
    _p("torque_n_m", (0.0, 0.0, 0.0), -10.0, 10.0, "constant torque on the truth, body FRD, N m", 3),
    _p("torque_from_s", 0.0, 0.0, 1e6, "time the torque starts, s"),
    _p("wind_speed_m_s", 0.0, 0.0, 30.0, "constant horizontal wind speed, m/s"),
    _p("wind_from_deg", 0.0, -360.0, 360.0, "direction the wind blows from, deg (0 = from north)"),
    _p("drag_area_m2", 0.04, 0.0, 2.0, "the vehicle's drag area Cd*A for the wind force, m^2"),
    _p("parasitic_drag_n_s2_m2", None, 0.0, 100.0, "truth parasitic drag per body axis, N s^2/m^2 "
                                                    "(default: the airframe's [aero])", 3),
    _p("rotor_drag_kg_rad", None, 0.0, 1.0, "truth rotor drag k_d of every rotor, kg/rad (default: the file's)"),
    _p("induced_inflow_kg_rad", None, 0.0, 1.0, "truth induced inflow k_z of every rotor, kg/rad"),
    _p("translational_lift_kg_m", None, 0.0, 10.0, "truth translational lift k_h of every rotor, kg/m"),
    _p("flapping_kg_m_rad", None, -1.0, 1.0, "truth blade flapping k_flap of every rotor, kg m/rad"),
    _p("aero_scale", 1.0, 0.0, 10.0, "every aerodynamic coefficient of the truth / its value (after the above)"),
    _p("delay_samples", 0, 0, 100, "extra control delay, samples"),
    _p("fault_aware", 1, 0, 1, "1: an actuator fault is announced to the flight stack, which re-solves the "
                               "allocation (CA_FAULT_AWARE); 0: announced, not re-solved"),
)}
#: the ``faults`` dimension's parameter: the flight's actuator faults, a tuple of
#: ``params.faults`` texts (none by default); not a number, so not among PARAMETERS' ranges
FAULTS = "faults"


@dataclass(frozen=True)
class Dimension:
    """One axis of a campaign (see the module docstring for the kinds)."""

    kind: str
    parameter: str | None = None
    values: tuple = ()              #: grid values, or set names for ``sets``
    labels: tuple[str, ...] = ()    #: grid labels (the summary's set names)
    n: int = 0                      #: ``seeds``
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    source: str | None = None       #: ``sets``


@dataclass(frozen=True)
class StableCriteria:
    pos_err_max_m: float = 2.0
    att_err_max_deg: float = 90.0
    final_pos_err_m: float = 0.5


@dataclass(frozen=True)
class CampaignSpec:
    """A campaign, as read and checked from its TOML file."""

    name: str
    file: str
    description: str
    section: str
    airframe: str
    scenario: str
    laws: tuple[str, ...]
    feedback: str
    rate_hz: float
    duration_s: float | None
    seed: int
    samples: int
    delay_samples: tuple[int, ...]
    stable: StableCriteria
    fixed: dict = field(default_factory=dict)
    dimensions: tuple[Dimension, ...] = ()
    claims: dict = field(default_factory=dict)

    @property
    def has_draws(self) -> bool:
        return any(d.kind in DISTRIBUTIONS for d in self.dimensions)

    def error(self, key: str, msg: str) -> CampaignSpecError:
        return CampaignSpecError(f"{self.file}: key '{key}': {msg}")


@dataclass(frozen=True)
class InertiaSet:
    """One of thesis Tables B.1-B.3: twenty diagonal inertia tensors (kg m^2)."""

    name: str
    caption: str
    range_pct: float
    diagonals: tuple[tuple[float, float, float], ...]


def load_inertia_sets(path: str | Path = INERTIA_FILE) -> dict[str, InertiaSet]:
    """Thesis Appendix B (``params/inertia_sets.toml``), each value checked to lie within its
    set's range of the nominal (B.1), to the table's rounding (5e-5 kg m^2)."""
    file = str(path)
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    top = TomlTable(data, "", file, CampaignSpecError)
    nom_t = TomlTable(top.table("nominal"), "nominal", file, CampaignSpecError)
    nominal = [nom_t.number(k, "kg m^2", 1e-6, 100.0) for k in ("ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2")]
    nom_t.done()
    sets = {}
    for name in [k for k in data if k != "nominal"]:
        t = TomlTable(top.table(name), name, file, CampaignSpecError)
        caption = t.string("caption")
        pct = t.number("range_pct", "%", 0.0, 100.0, lo_open=True)
        cols = []
        for i, key in enumerate(("ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2")):
            lo, hi = nominal[i] * (1 - pct / 100) - 5e-5, nominal[i] * (1 + pct / 100) + 5e-5
            cols.append(t.vector(key, 20, "kg m^2", lo, hi))
        t.done()
        sets[name] = InertiaSet(name, caption, pct, tuple(tuple(float(c[k]) for c in cols) for k in range(20)))
    top.done()
    if not sets:
        raise CampaignSpecError(f"{file}: no inertia set")
    return sets


# --------------------------------------------------------------------------------------------
# Spec loading
# --------------------------------------------------------------------------------------------

def builtin_campaigns() -> dict[str, Path]:
    """The built-in campaigns by name (``params/campaigns/*.toml``)."""
    return {p.stem: p for p in sorted(CAMPAIGN_DIR.glob("*.toml"))}


def campaign_path(name_or_path: str) -> Path:
    """A built-in's file by name, or the path of a user's TOML; CampaignSpecError otherwise."""
    builtins = builtin_campaigns()
    if name_or_path in builtins:
        return builtins[name_or_path]
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise CampaignSpecError(f"{name_or_path}: no such file")
        return p
    raise CampaignSpecError(f"unknown campaign {name_or_path!r}: built-ins are {', '.join(builtins)}, "
                            "or give the path of a .toml spec")


def load_campaign(name_or_path: str) -> CampaignSpec:
    """Read and check a campaign spec (a built-in's name or a TOML file's path)."""
    path = campaign_path(name_or_path)
    file = str(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignSpecError(f"{file}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise CampaignSpecError(f"{file}: cannot be read: {exc.strerror}") from None
    return parse_campaign(data, file, path.stem)


def _strings(t: TomlTable, key: str, required: bool = True) -> tuple[str, ...] | None:
    value = t.data.get(key) if t.has(key) else None
    t.used.add(key)
    if value is None:
        if required:
            raise t.err(key, "missing (required: a non-empty list of strings)")
        return None
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise t.err(key, f"must be a list of strings, got {value!r}")
    if not value:
        raise t.err(key, "is empty: a campaign needs at least one")
    if len(set(value)) != len(value):
        raise t.err(key, f"lists a value twice: {value!r}")
    return tuple(value)


def _integer(t: TomlTable, key: str, lo: int, hi: int, default: int | None) -> int:
    value = t.data.get(key, default)
    t.used.add(key)
    if value is None:
        raise t.err(key, f"missing (required: an integer in [{lo}, {hi}])")
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise t.err(key, f"must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def _delays(t: TomlTable) -> tuple[int, ...]:
    value = t.data.get("delay_samples", [0])
    t.used.add("delay_samples")
    if not isinstance(value, list) or not value:
        raise t.err("delay_samples", f"must be a non-empty list of integers in [0, 100], got {value!r}")
    return check_delays(value, lambda msg: t.err("delay_samples", msg))


def check_delays(values, err) -> tuple[int, ...]:
    """Extra control delays: distinct integers in [0, 100] samples."""
    if not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 100 for v in values):
        raise err(f"must be integers in [0, 100] (samples), got {list(values)!r}")
    if len(set(values)) != len(values):
        raise err(f"lists a delay twice: {list(values)!r}")
    return tuple(values)


#: a law's declared parameter: PX4 style, 1-16 characters of A-Z, 0-9, _ (``autopilot.control``)
LAW_PARAMETER = re.compile(r"[A-Z][A-Z0-9_]{0,15}")


def law_parameter(name: str) -> ParameterSpec | None:
    """The campaign-side spec of a law's parameter ``name`` (any finite number here; its range is
    the law's declaration, checked when the campaign is expanded with its laws), or None when
    ``name`` is not of that form."""
    if not LAW_PARAMETER.fullmatch(name):
        return None
    return ParameterSpec(name, None, -math.inf, math.inf, "a parameter the campaign's laws declare")


def campaign_parameter(name: str) -> ParameterSpec | None:
    """The spec of a campaign parameter: one of :data:`PARAMETERS`, or a law's (upper case)."""
    return PARAMETERS.get(name) or law_parameter(name)


def _parameter(t: TomlTable, key: str, allow_vector: bool = True) -> ParameterSpec:
    name = t.string(key)
    spec = campaign_parameter(name)
    if spec is None:
        raise t.err(key, f"unknown parameter {name!r}; known: {', '.join(PARAMETERS)} or a parameter the laws "
                         "declare (upper case, e.g. GEO_KP)")
    if spec.size != 1 and not allow_vector:
        raise t.err(key, f"{name!r} is a vector: it can be fixed or gridded, not drawn")
    if name == "delay_samples":
        raise t.err(key, "the delay is the top-level 'delay_samples' list (or --delay), not a dimension")
    return spec


def _grid(t: TomlTable, where: str) -> Dimension:
    spec = _parameter(t, "parameter")
    values = t.data.get("values")
    t.used.add("values")
    if not isinstance(values, list):
        raise t.err("values", f"must be a list of values of {spec.name!r}, got {values!r}")
    if not values:
        raise t.err("values", "is empty: a grid needs at least one value")
    checked = tuple(spec.check(v, lambda msg, i=i: t.err(f"values[{i}]", msg)) for i, v in enumerate(values))
    labels = _strings(t, "labels", required=False) or ()
    if labels and len(labels) != len(checked):
        raise t.err("labels", f"has {len(labels)} labels for {len(checked)} values")
    if len(set(checked)) != len(checked):
        raise t.err("values", f"lists a value twice: {values!r}")
    return Dimension("grid", spec.name, checked, labels)


def _faults(t: TomlTable) -> Dimension:
    """A ``faults`` dimension: per point, the fault texts (canonical: as ``str`` of the parsed
    fault) flown together; "none" is the healthy flight."""
    from params.faults import FaultError, parse_fault

    values = t.data.get("values")
    t.used.add("values")
    if not isinstance(values, list) or not values:
        raise t.err("values", f"must be a non-empty list of fault texts (or lists of them, or 'none'), got {values!r}")
    points = []
    for i, v in enumerate(values):
        texts = [] if v == "none" else [v] if isinstance(v, str) else v
        if not isinstance(texts, list) or not all(isinstance(x, str) for x in texts):
            raise t.err(f"values[{i}]", f"must be a fault text, a list of them or 'none', got {v!r}")
        try:
            points.append(tuple(str(parse_fault(x)) for x in texts))
        except FaultError as exc:
            raise t.err(f"values[{i}]", str(exc)) from None
    labels = _strings(t, "labels", required=False) or tuple(", ".join(p) or "no fault" for p in points)
    if len(labels) != len(points):
        raise t.err("labels", f"has {len(labels)} labels for {len(points)} values")
    if len(set(points)) != len(points):
        raise t.err("values", "lists the same faults twice")
    return Dimension("faults", FAULTS, tuple(points), tuple(labels))


def _distribution(t: TomlTable, kind: str) -> Dimension:
    spec = _parameter(t, "parameter", allow_vector=False)
    big = 1e9
    if kind == "normal":
        mean = t.number("mean", "", -big, big)
        std = t.number("std", "", 0.0, big, lo_open=True)
        low = t.number("low", "", -big, big, required=False)
        high = t.number("high", "", -big, big, required=False)
        if low is not None and high is not None and not low < high:
            raise t.err("high", f"must be above low ({low:g}), got {high:g}")
        return Dimension(kind, spec.name, low=low, high=high, mean=mean, std=std)
    low = t.number("low", "", 0.0 if kind == "loguniform" else -big, big, lo_open=kind == "loguniform")
    high = t.number("high", "", -big, big)
    if not low < high:
        raise t.err("high", f"must be above low ({low:g}), got {high:g}")
    for name, v in (("low", low), ("high", high)):
        spec.check(v, lambda msg, name=name: t.err(name, msg))
    return Dimension(kind, spec.name, low=low, high=high)


def _dimension(data: Any, where: str, file: str, set_names: tuple[str, ...]) -> Dimension:
    t = TomlTable(data, where, file, CampaignSpecError)
    kind = t.string("kind", KINDS)
    if kind == "grid":
        d = _grid(t, where)
    elif kind == "sets":
        source = t.string("source", SET_SOURCES)
        names = _strings(t, "names")
        for i, n in enumerate(names):
            if n not in set_names:
                raise t.err(f"names[{i}]", f"unknown set {n!r}; {source} has {', '.join(set_names)}")
        d = Dimension("sets", values=names, source=source)
    elif kind == "seeds":
        d = Dimension("seeds", n=_integer(t, "n", 1, 1_000_000, None))
    elif kind == "faults":
        d = _faults(t)
    else:
        d = _distribution(t, kind)
    t.done()
    return d


def _dimensions(top: TomlTable, file: str) -> tuple[Dimension, ...]:
    raw = top.data.get("dimensions", [])
    top.used.add("dimensions")
    if not isinstance(raw, list):
        raise top.err("dimensions", "must be an array of tables ([[dimensions]])")
    set_names = tuple(load_inertia_sets())
    dims = tuple(_dimension(d, f"dimensions[{i}]", file, set_names) for i, d in enumerate(raw))
    seen: dict[str, int] = {}
    for i, d in enumerate(dims):
        if d.parameter is not None:
            if d.parameter in seen:
                raise CampaignSpecError(f"{file}: key 'dimensions[{i}].parameter': {d.parameter!r} is already "
                                        f"varied by dimensions[{seen[d.parameter]}]")
            seen[d.parameter] = i
    samplers = [i for i, d in enumerate(dims) if d.kind in SAMPLE_KINDS]
    if len(samplers) > 1:
        raise CampaignSpecError(f"{file}: key 'dimensions[{samplers[1]}].kind': a campaign has one sample "
                                f"dimension (sets or seeds), dimensions[{samplers[0]}] is one already")
    if samplers and any(d.kind in DISTRIBUTIONS for d in dims):
        raise CampaignSpecError(f"{file}: key 'dimensions[{samplers[0]}].kind': random draws already make "
                                "the samples (their number is 'samples'); sets and seeds cannot be added")
    return dims


def parse_campaign(data: dict, file: str, stem: str) -> CampaignSpec:
    """Check a parsed spec (see the module docstring); CampaignSpecError names file and key."""
    top = TomlTable(data, "", file, CampaignSpecError)
    name = top.string("name", required=False) or stem
    description = top.string("description", required=False) or ""
    section = top.string("section", required=False) or ""
    airframe = top.string("airframe", required=False) or "tiltarm"
    scenario = top.string("scenario")
    laws = _strings(top, "laws")
    feedback = top.string("feedback", FEEDBACKS)
    rate = top.number("rate_hz", "Hz", 1.0, 2000.0, required=False)
    duration = top.number("duration_s", "s", 0.0, 86400.0, lo_open=True, required=False)
    seed = _integer(top, "seed", 0, 2 ** 63 - 1, 0)
    dims = _dimensions(top, file)
    has_draws = any(d.kind in DISTRIBUTIONS for d in dims)
    samples = _integer(top, "samples", 1, 10_000_000, None if has_draws else 1)
    if top.has("samples") and not has_draws:
        raise top.err("samples", "is the number of random draws, and no dimension is a distribution")
    delays = _delays(top)
    st = TomlTable(top.table("stable", required=False) or {}, "stable", file, CampaignSpecError)
    d = StableCriteria()
    stable = StableCriteria(st.number("pos_err_max_m", "m", 0.0, 1e6, lo_open=True, required=False) or d.pos_err_max_m,
                            st.number("att_err_max_deg", "deg", 0.0, 180.0, lo_open=True, required=False)
                            or d.att_err_max_deg,
                            st.number("final_pos_err_m", "m", 0.0, 1e6, lo_open=True, required=False)
                            or d.final_pos_err_m)
    st.done()
    fx = TomlTable(top.table("fixed", required=False) or {}, "fixed", file, CampaignSpecError)
    fixed = {}
    for key in list(fx.data):
        spec = campaign_parameter(key)
        if spec is None:
            raise fx.err(key, f"unknown parameter; known: {', '.join(PARAMETERS)} or a parameter the laws declare "
                              "(upper case, e.g. GEO_KP)")
        fx.used.add(key)
        fixed[key] = spec.check(fx.data[key], lambda msg, key=key: fx.err(key, msg))
        if any(dim.parameter == key for dim in dims):
            raise fx.err(key, "is also a dimension of the campaign")
    cl = TomlTable(top.table("claims", required=False) or {}, "claims", file, CampaignSpecError)
    claims = {law: cl.string(law) for law in list(cl.data)}
    for law in claims:
        if law not in laws:
            raise cl.err(law, f"is not one of the campaign's laws ({', '.join(laws)})")
    top.done()
    if rate is None:
        rate = 250.0 if feedback == "estimator" else 100.0
    return CampaignSpec(name, file, description, section, airframe, scenario, laws, feedback, rate, duration,
                        seed, samples, delays, stable, fixed, dims, claims)
