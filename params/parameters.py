"""Flight-stack parameter declarations (``params/parameters.toml``) and their validating loader.

Declared once, served three ways: the flight stack's defaults, the MAVLink PARAM protocol
(names <= 16 characters, REAL32 or INT32), and parameter files. Depends on nothing else here.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from params.errors import BadInput, UnknownParameter

PARAMETERS_FILE = Path(__file__).with_name("parameters.toml")
_TARGET = re.compile(r"^(commander|controller|belief|allocation|sim)\.([a-z_][a-z0-9_]*)(?:\[(\d)\])?$")


class ParameterError(BadInput):
    """A bad declaration, name, value or parameter file."""


class UnknownParameterName(ParameterError, UnknownParameter):
    """A name that is no parameter of the flight stack (nor of the law it flies)."""


@dataclass(frozen=True)
class ParamSpec:
    name: str                 #: <= 16 characters
    group: str                #: "commander", "controller.<law>" or "belief"
    #: "commander", "controller", "belief", "allocation" or "sim" (the physics': forwarded over HIL)
    kind: str
    field: str                #: the attribute / constructor option it sets
    index: int | None         #: element of a tuple option (or diagonal entry of a matrix)
    type: str                 #: "float" or "int"
    default: float            #: NaN for belief values: the airframe file's
    min: float
    max: float
    unit: str
    description: str

    def check(self, value) -> float:
        """The value as stored (float, or int for INT32), or ParameterError saying why not."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{self.name}: {value!r} is not a number")
        v = float(value)
        if not math.isfinite(v):
            raise ParameterError(f"{self.name}: {value!r} is not finite")
        if self.type == "int":
            if v != round(v):
                raise ParameterError(f"{self.name}: {value!r} is not an integer")
            v = float(int(round(v)))
        if not self.min <= v <= self.max:
            raise ParameterError(f"{self.name}: {v:g} out of range [{self.min:g}, {self.max:g}] {self.unit}".rstrip())
        return v


def load_parameter_specs(path: str | Path = PARAMETERS_FILE) -> dict[str, list[ParamSpec]]:
    """group -> its ParamSpecs, in file order; ParameterError on any bad declaration."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(f"{path}: {exc}") from None
    groups: dict[str, list[ParamSpec]] = {}

    def walk(prefix: str, table: dict) -> None:
        for key, val in table.items():
            if isinstance(val, dict) and "target" not in val:
                walk(f"{prefix}.{key}" if prefix else key, val)
            elif prefix.split(".")[0] == "controller":
                raise ParameterError(f"{path}: [{prefix}] {key}: a control law's parameters are declared beside "
                                     "its class (@control_law(..., parameters=[Param(...)]), autopilot.control)")
            else:
                groups.setdefault(prefix, []).append(_spec(path, prefix, key, val))
    walk("", data)
    for group, specs in groups.items():
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ParameterError(f"{path}: [{group}] declares a name twice")
    return groups


def _spec(path: Path, group: str, name: str, val) -> ParamSpec:
    return make_spec(f"{path}: [{group}] {name}", group, name, val)


def make_spec(where: str, group: str, name: str, val) -> ParamSpec:
    """One declaration checked: ``val`` holds exactly ``target``, ``type``, ``default``, ``min``,
    ``max``, ``unit`` and ``description``; ``where`` starts each error (the file and table, or
    the law that declares it). ParameterError names what is wrong."""
    if not isinstance(val, dict):
        raise ParameterError(f"{where}: expected an inline table")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name):
        raise ParameterError(f"{where}: names are 1-16 characters A-Z, 0-9, _ (starting with a letter)")
    keys = {"target", "type", "default", "min", "max", "unit", "description"}
    if set(val) != keys:
        raise ParameterError(f"{where}: keys must be exactly {sorted(keys)}, got {sorted(val)}")
    m = _TARGET.match(str(val["target"]))
    if m is None:
        raise ParameterError(f"{where}: target {val['target']!r} is not commander.X, controller.X, belief.X, "
                             "allocation.X or sim.X")
    kind, field, index = m.group(1), m.group(2), m.group(3)
    if not (group == kind or group.startswith("controller.") and kind == "controller"):
        raise ParameterError(f"{where}: a {kind} target in group [{group}]")
    if val["type"] not in ("float", "int"):
        raise ParameterError(f"{where}: type must be float or int")
    try:
        lo, hi, default = (float(val[k]) for k in ("min", "max", "default"))
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: min, max and default must be numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ParameterError(f"{where}: bad range [{lo}, {hi}]")
    if not (math.isnan(default) and kind == "belief") and not lo <= default <= hi:
        raise ParameterError(f"{where}: default {default} outside [{lo}, {hi}]")
    if val["type"] == "int" and default != round(default):
        raise ParameterError(f"{where}: the default {default} of an int parameter is not an integer")
    return ParamSpec(name, group, kind, field, None if index is None else int(index), val["type"], default,
                     lo, hi, str(val["unit"]), str(val["description"]))


def read_parameter_file(path: str | Path) -> dict[str, float]:
    """A parameter file: one ``NAME VALUE`` per line (MAVProxy's format; ``#`` comments)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: {exc}") from None
    out: dict[str, float] = {}
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2:
            raise ParameterError(f"{path}:{n}: expected 'NAME VALUE', got {line!r}")
        try:
            out[parts[0]] = float(parts[1])
        except ValueError:
            raise ParameterError(f"{path}:{n}: {parts[1]!r} is not a number") from None
    return out


def write_parameter_file(path: str | Path, values: dict[str, float]) -> None:
    """Write ``NAME VALUE`` lines atomically (``params.files.atomic_write``: a crash leaves the
    old file or the new one, never half of one)."""
    from params.files import atomic_write

    def write(fh) -> None:
        fh.write("# tiltsitl parameters: NAME VALUE\n")
        for name, v in values.items():
            fh.write(f"{name} {v!r}\n")

    atomic_write(path, write)
