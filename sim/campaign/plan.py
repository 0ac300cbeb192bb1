"""A campaign spec expanded into its flights: coordinates, seeds and stable ids.

Order: law, then delay, then the product of the dimensions in the spec's order (a ``sets``
dimension contributes its sets' samples, a ``seeds`` dimension its replicates, random draws
the ``samples`` draws). Every flight of sample index k (the 1-based column of a thesis table,
the replicate, the draw) takes the k-th child of ``numpy.random.SeedSequence(seed).spawn``;
that child spawns two: the first draws the sample's random parameters, the second gives the
flight's own ``seed`` (its noise). So the flights of one sample share their draws and noise
across laws, delays and grid points (common random numbers: differences between laws are the
laws'), and a campaign is reproducible from its spec and root seed.

A flight's id is a hash of what the flight depends on: the flight-defining part of the spec
(airframe, scenario, feedback, rate, duration, stability criteria, fixed parameters), its
coordinates and its seed. It does not depend on the flights beside it: ``--n 200`` after
``--n 100`` with ``--resume`` flies only the 100 new draws.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from typing import Any

import numpy as np

from params import BadInput, list_airframes, load_airframe
from params.campaign import (DISTRIBUTIONS, FAULTS, LAW_PARAMETER, PARAMETERS, CampaignSpec, CampaignSpecError,
                             check_delays, load_inertia_sets)
from sim.campaign.flight import FlightPlan, default_parameters


def canonical(value: Any) -> Any:
    """JSON-ready form: tuples and arrays as lists, numpy scalars as Python numbers."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return [canonical(v) for v in value]
    if isinstance(value, dict):
        return {str(k): canonical(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


def _digest(obj: Any) -> str:
    text = json.dumps(canonical(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_laws(spec: CampaignSpec) -> list:
    """The campaign's laws (``autopilot.control.registry.LawInfo``), each loaded from its spec (a
    registered name, ``FILE.py:Class`` or ``package.module:Class``); CampaignSpecError naming
    the ``laws`` entry otherwise. Two entries may not declare the same name."""
    from autopilot.control import LawError, load_law

    out, names = [], {}
    for i, law in enumerate(spec.laws):
        try:
            info = load_law(law)
        except LawError as exc:
            raise spec.error(f"laws[{i}]", str(exc)) from None
        if info.name in names:
            raise spec.error(f"laws[{i}]", f"{law!r} declares the name {info.name!r}, as laws[{names[info.name]}] does")
        names[info.name] = i
        out.append(info)
    return out


def law_sources(laws) -> dict:
    """The sources of the laws that are not registered (files, modules): name -> where from (the
    campaign's defining part records them, with a file's SHA-256)."""
    return {info.name: info.source.as_dict() for info in laws if info.source.kind in ("file", "module")}


def _check_names(spec: CampaignSpec, deep: bool = True) -> float:
    """Laws, scenario and airframe exist (and, ``deep``, fit together: each law is built once
    for the airframe); returns the flight duration."""
    from autopilot.allocation import Allocator
    from autopilot.control import LawError
    from autopilot.references import build_reference

    try:
        ref = build_reference(spec.scenario)
    except BadInput as exc:
        raise spec.error("scenario", str(exc)) from None
    try:
        belief = load_airframe(spec.airframe)
    except (BadInput, OSError) as exc:
        raise spec.error("airframe", f"{exc} (built-ins: {', '.join(list_airframes())})") from None
    laws = load_laws(spec)
    _check_law_parameters(spec, laws)
    for i, info in enumerate(laws):
        if info.capabilities.airborne_start and not ref.airborne:
            raise spec.error(f"laws[{i}]", f"{info.name!r} needs an airborne start and {spec.scenario!r} starts on "
                                           "the ground")
        if not deep:
            continue
        try:
            info.make(belief, Allocator(belief), spec.rate_hz, **ref.options_for(info.name))
        except LawError as exc:
            raise spec.error(f"laws[{i}]", f"{info.name!r} cannot fly {belief.name!r}: {exc}") from None
    duration = ref.duration
    if spec.duration_s is not None:
        if spec.duration_s > duration + 1e-9:
            raise spec.error("duration_s", f"{spec.duration_s:g} s is longer than the scenario "
                                           f"{spec.scenario!r} ({duration:g} s)")
        duration = spec.duration_s
    n = duration * spec.rate_hz
    if abs(n - round(n)) > 1e-6:
        raise spec.error("duration_s", f"{duration:g} s is not a whole number of control periods "
                                       f"(1/{spec.rate_hz:g} s)")
    return duration


def law_parameters(spec: CampaignSpec) -> list[str]:
    """The laws' parameters the spec fixes or varies (upper case: ``params.campaign.law_parameter``)."""
    names = [k for k in spec.fixed if LAW_PARAMETER.fullmatch(k)]
    names += [d.parameter for d in spec.dimensions if d.parameter is not None and LAW_PARAMETER.fullmatch(d.parameter)]
    return list(dict.fromkeys(names))


def _check_law_parameters(spec: CampaignSpec, laws) -> None:
    """Each law parameter the spec sets is declared by every law of the campaign, and each of its
    fixed and grid values is within the law's range (a drawn one is clipped by ``low``/``high``:
    they must be within it too)."""
    for name in law_parameters(spec):
        for info in laws:
            decl = {s.name: s for s in info.parameters}.get(name)
            if decl is None:
                raise spec.error(name if name in spec.fixed else "dimensions",
                                 f"{name} is not a parameter of law {info.name!r} (its parameters: "
                                 f"{', '.join(s.name for s in info.parameters) or 'none'})")
            values = [spec.fixed[name]] if name in spec.fixed else []
            for d in spec.dimensions:
                if d.parameter == name:
                    values += list(d.values) + [v for v in (d.low, d.high) if v is not None]
            for v in values:
                try:
                    decl.check(v)
                except BadInput as exc:
                    raise spec.error(name if name in spec.fixed else "dimensions",
                                     f"law {info.name!r}: {exc}") from None


def _draw(dim, rng: np.random.Generator) -> float:
    """One value of a distribution dimension (a ``normal`` one clipped to its bounds)."""
    if dim.kind == "uniform":
        return float(rng.uniform(dim.low, dim.high))
    if dim.kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(dim.low), math.log(dim.high))))
    v = float(rng.normal(dim.mean, dim.std))
    lo = dim.low if dim.low is not None else -math.inf
    hi = dim.high if dim.high is not None else math.inf
    return min(max(v, lo), hi)


def _axes(spec: CampaignSpec, n_samples: int | None):
    """Per dimension, its points: (label or None, sample index or None, parameter values)."""
    axes = []
    sets = load_inertia_sets()
    for dim in spec.dimensions:
        if dim.kind == "grid":
            labels = dim.labels or tuple(f"{dim.parameter}={canonical(v)}" for v in dim.values)
            axes.append([(lab, None, {dim.parameter: v}) for lab, v in zip(labels, dim.values)])
        elif dim.kind == "faults":
            axes.append([(lab, None, {FAULTS: v}) for lab, v in zip(dim.labels, dim.values)])
        elif dim.kind == "sets":
            axes.append([(name, k + 1, dict(zip(("ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2"), diag)))
                         for name in dim.values for k, diag in enumerate(sets[name].diagonals)])
        elif dim.kind == "seeds":
            axes.append([(None, k, {}) for k in range(n_samples or dim.n)])
    if spec.has_draws:
        axes.append([(None, k, None) for k in range(n_samples or spec.samples)])
    return axes


def _seeds(spec: CampaignSpec, root: int, axes) -> list:
    """Per sample index: (the flight's seed, the sample's random parameter values)."""
    count = max([len(a) for a in axes if a and a[0][1] is not None] + [1])
    children = np.random.SeedSequence(root).spawn(count)
    out = []
    draws = [d for d in spec.dimensions if d.kind in DISTRIBUTIONS]
    for child in children:
        draw_ss, fly_ss = child.spawn(2)
        rng = np.random.default_rng(draw_ss)
        values = {d.parameter: _draw(d, rng) for d in draws}
        out.append((int(fly_ss.generate_state(1)[0]), values))
    return out


def expand(spec: CampaignSpec, n: int | None = None, delays=None, seed: int | None = None,
           deep: bool = True) -> list[FlightPlan]:
    """The campaign's flights (see the module docstring). ``n`` overrides the number of random
    draws or seed replicates, ``delays`` the spec's ``delay_samples``, ``seed`` its root seed;
    CampaignSpecError for a spec (or an override) that cannot be flown (``deep``: each law's
    flight core is built once to be sure; without, only the names are checked)."""
    duration = _check_names(spec, deep)
    if n is not None:
        if not any(d.kind == "seeds" for d in spec.dimensions) and not spec.has_draws:
            raise CampaignSpecError(f"--n: campaign {spec.name!r} has no random draws or seeds to count "
                                    f"({spec.file})")
        if not (isinstance(n, int) and n >= 1):
            raise CampaignSpecError(f"--n must be a positive integer, got {n!r}")
    delays = spec.delay_samples if delays is None else check_delays(
        list(delays), lambda msg: CampaignSpecError(f"--delay {msg}"))
    root = spec.seed if seed is None else seed
    if not (isinstance(root, int) and 0 <= root < 2 ** 63):
        raise CampaignSpecError(f"--seed must be an integer in [0, 2^63), got {root!r}")
    if spec.feedback == "truth" and ("noise_scale" in spec.fixed or any(
            d.parameter == "noise_scale" for d in spec.dimensions)):
        raise spec.error("feedback", "noise_scale is set but 'truth' feedback has no noise "
                                     "(use 'truth+noise' or 'estimator')")
    axes = _axes(spec, n)
    seeds = _seeds(spec, root, axes)
    base = default_parameters()
    base.update(spec.fixed)
    laws = load_laws(spec)
    defining = defining_part(spec, duration, laws)
    plans = []
    for law, delay in itertools.product(laws, delays):
        code = (law.source.text, law.source.sha256) if law.source.kind == "file" else None
        for point in itertools.product(*axes):
            coords, params, labels, sample = {"law": law.name}, dict(base), [], 0
            for label, k, values in point:
                if label is not None:
                    labels.append(label)
                if k is not None:
                    sample = k
                params.update(values if values is not None else {})
            seed_k, drawn = seeds[sample - 1 if any(d.kind == "sets" for d in spec.dimensions) else sample]
            params.update(drawn)
            params["delay_samples"] = delay
            coords.update({"set": " ".join(labels) or "all", "sample": sample, "delay_samples": delay})
            coords.update({name: params[name] for name in (*PARAMETERS, FAULTS, *law_parameters(spec))
                           if name in _varied(spec)})
            coords = canonical(coords)
            plans.append(FlightPlan(flight_id(defining, coords, seed_k), spec.airframe, spec.scenario, law.spec,
                                    spec.feedback, spec.rate_hz, duration, tuple(defining["stable"]), params,
                                    coords, seed_k, code))
    return plans


def defining_part(spec: CampaignSpec, duration: float, laws=None) -> dict:
    """What every flight of the campaign depends on besides its coordinates and seed; with laws
    that are not registered (``laws``: the loaded laws), where each came from (``laws``: name ->
    kind, spec, and a file's path and SHA-256): a law's code is part of what its flights are."""
    out = {"airframe": spec.airframe, "scenario": spec.scenario, "feedback": spec.feedback,
           "rate_hz": spec.rate_hz, "duration_s": duration, "fixed": spec.fixed,
           "stable": [spec.stable.pos_err_max_m, spec.stable.att_err_max_deg, spec.stable.final_pos_err_m]}
    sources = law_sources(laws if laws is not None else load_laws(spec))
    if sources:
        out["laws"] = sources
    return canonical(out)


def flight_id(defining: dict, coords: dict, seed: int) -> str:
    """The stable id of a flight: a hash of (the spec's defining part, coordinates, seed)."""
    return _digest({"spec": defining, "coords": coords, "seed": seed})


def plan_from_record(defining: dict, record: dict) -> FlightPlan:
    """The flight of a ``results.jsonl`` line, rebuilt from its coordinates and seed (its id
    recomputed must be the line's: CampaignSpecError otherwise)."""
    params = default_parameters()
    params.update({k: tuple(v) if isinstance(v, list) else v for k, v in defining["fixed"].items()})
    coord_keys = ["law", "set", "sample", "delay_samples"] + [k for k in PARAMETERS if k in record
                                                              and k != "delay_samples"]
    coord_keys += [k for k in record if LAW_PARAMETER.fullmatch(k)]          # a law's parameter varied
    missing = [k for k in ("law", "set", "sample", "delay_samples", "seed") if k not in record]
    if missing:
        raise CampaignSpecError(f"flight {record.get('id')!r}: its line lacks {', '.join(missing)}")
    coords = {k: record[k] for k in coord_keys}
    params.update({k: tuple(v) if isinstance(v, list) else v for k, v in coords.items()
                   if k in PARAMETERS or LAW_PARAMETER.fullmatch(k)})
    fid = flight_id(defining, coords, record["seed"])
    if fid != record["id"]:
        raise CampaignSpecError(f"flight {record['id']!r}: its coordinates and seed hash to {fid}: the line "
                                "or the campaign.json beside it was edited")
    law, code = record["law"], None
    source = defining.get("laws", {}).get(law)
    if source is not None:
        from autopilot.control import LawError, load_law

        try:
            info = load_law(source["spec"], sha256=source.get("sha256"))
        except LawError as exc:
            raise CampaignSpecError(f"flight {record['id']!r}: law {law!r}: {exc}") from None
        law = info.spec
        code = (info.source.text, info.source.sha256) if info.source.kind == "file" else None
    return FlightPlan(fid, defining["airframe"], defining["scenario"], law, defining["feedback"],
                      defining["rate_hz"], defining["duration_s"], tuple(defining["stable"]), params, coords,
                      record["seed"], code)


def _varied(spec: CampaignSpec) -> set[str]:
    """The parameters the dimensions set (recorded among a flight's coordinates)."""
    names = {d.parameter for d in spec.dimensions if d.parameter is not None}
    if any(d.kind == "sets" for d in spec.dimensions):
        names |= {"ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2"}
    return names
