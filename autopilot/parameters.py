"""The flight stack's parameter set: values of the declarations in ``params/parameters.toml``.

Pure: no MAVLink, no files (the GCS link and ``params.parameters`` do those). A value is
checked against its declaration (number, finite, integer when INT, range) before it is stored;
a rejected value changes nothing. What the values configure:

- ``commander.*``: fields of :class:`autopilot.modes.CommanderConfig`;
- ``controller.*``: constructor options of the law that flies (``X[i]`` = element i of a tuple
  option), declared beside the law's class (``autopilot.control.registry``); only the flying
  law's parameters are served;
- ``belief.*``: the belief airframe (``inertia_kg_m2[i]`` = the i-th diagonal entry;
  ``thrust_coef_scale`` / ``drag_coef_scale`` multiply every rotor's Kt / Kq); a NaN default
  means the airframe file's value. They may change only while disarmed;
- ``allocation.*``: fields of :class:`autopilot.allocation.AllocationConfig` (the strategy, the
  weights, the null-space objective, fault awareness);
- ``sim.*``: the physics' world (``SIM_WIND_N/E/D``): the flight stack does not use them, it
  forwards each change to the physics over the HIL link (``autopilot.app``).

On the wire (``autopilot.mavlink.gcs_link``) a ``float`` parameter is a MAVLink REAL32 and an
``int`` one an INT32 in PX4's bytewise encoding, as PX4 serves them (MAVSDK's ``set_param_int``,
MAVProxy and QGroundControl read them so); the parameter metadata (``autopilot.mavlink.metadata``)
is built from the same declarations.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from autopilot.allocation import AllocationConfig
from autopilot.modes import CommanderConfig
from params import Airframe
from params.parameters import ParameterError, ParamSpec, UnknownParameterName, load_parameter_specs


class Parameters:
    """The flight stack's parameters: the commander's, the flying law's (``law``: its declared
    ``ParamSpec`` list, see ``LawInfo.parameters``), the belief's, the allocation's and the
    physics'. A law parameter whose name is one of the flight stack's is refused."""

    def __init__(self, law: Sequence[ParamSpec], airframe: Airframe, specs: dict[str, list[ParamSpec]] | None = None):
        groups = load_parameter_specs() if specs is None else specs
        stack = [*groups.get("commander", []), *groups.get("belief", []), *groups.get("allocation", []),
                 *groups.get("sim", [])]
        taken = {s.name for s in stack}
        for s in law:
            if s.name in taken:
                raise ParameterError(f"{s.group}: parameter {s.name} is one of the flight stack's; a law's "
                                     "parameters need names of their own")
        self.specs: list[ParamSpec] = [*groups.get("commander", []), *law, *groups.get("belief", []),
                                       *groups.get("allocation", []), *groups.get("sim", [])]
        self._by_name = {s.name: s for s in self.specs}
        self.values: dict[str, float] = {}
        for s in self.specs:
            v = s.default
            if s.kind == "belief" and math.isnan(v):
                v = _airframe_value(airframe, s)
            elif s.kind == "allocation":
                v = airframe.allocation.get(s.field, v)      # the airframe file's [allocation] choice
            self.values[s.name] = float(v)

    def __len__(self) -> int:
        return len(self.specs)

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def spec(self, name: str) -> ParamSpec:
        if name not in self._by_name:
            raise UnknownParameterName(f"unknown parameter {name!r}")
        return self._by_name[name]

    def index(self, name: str) -> int:
        return self.specs.index(self.spec(name))

    def set(self, name: str, value) -> float:
        """Store ``value`` (checked); returns the stored value. ParameterError: nothing changed."""
        v = self.spec(name).check(value)
        self.values[name] = v
        return v

    def commander_config(self) -> CommanderConfig:
        kw = {}
        for s in self.specs:
            if s.kind == "commander":
                kw[s.field] = int(self.values[s.name]) if s.type == "int" else self.values[s.name]
        return dataclasses.replace(CommanderConfig(), **kw)

    def allocation_config(self) -> AllocationConfig:
        kw = {}
        for s in self.specs:
            if s.kind == "allocation":
                kw[s.field] = int(self.values[s.name]) if s.type == "int" else self.values[s.name]
        return AllocationConfig(**kw)

    def controller_options(self) -> dict:
        opts: dict = {}
        for s in self.specs:
            if s.kind != "controller":
                continue
            if s.index is None:
                opts[s.field] = self.values[s.name]
            else:
                lst = opts.setdefault(s.field, [])
                while len(lst) <= s.index:
                    lst.append(math.nan)
                lst[s.index] = self.values[s.name]
        return {k: tuple(v) if isinstance(v, list) else v for k, v in opts.items()}

    def belief_airframe(self, airframe: Airframe) -> Airframe:
        changes: dict = {}
        inertia = np.array(airframe.inertia_kg_m2, dtype=float)
        scales = {"thrust_coef_scale": 1.0, "drag_coef_scale": 1.0}
        for s in self.specs:
            if s.kind != "belief":
                continue
            if s.field in scales:
                scales[s.field] = self.values[s.name]
            elif s.field == "inertia_kg_m2":
                inertia[s.index, s.index] = self.values[s.name]
                changes["inertia_kg_m2"] = inertia
            else:
                changes[s.field] = self.values[s.name]
        if scales["thrust_coef_scale"] != 1.0 or scales["drag_coef_scale"] != 1.0:
            changes["rotors"] = tuple(dataclasses.replace(
                r, thrust_coef_n_s2=r.thrust_coef_n_s2 * scales["thrust_coef_scale"],
                drag_coef_n_m_s2=r.drag_coef_n_m_s2 * scales["drag_coef_scale"]) for r in airframe.rotors)
        return dataclasses.replace(airframe, **changes) if changes else airframe


def _airframe_value(airframe: Airframe, s: ParamSpec) -> float:
    v = getattr(airframe, s.field)
    if s.index is not None:
        v = np.asarray(v)[s.index, s.index] if np.ndim(v) == 2 else np.asarray(v)[s.index]
    return float(v)
