"""Mission, fence and rally files as QGroundControl, MAVProxy and Mission Planner write them.

- **QGroundControl plans** (``.plan``, JSON): ``{"fileType": "Plan", "version": 1, "mission":
  {"items": [...], "plannedHomePosition": [lat, lon, alt]}, "geoFence": {"polygons": [...],
  "circles": [...]}, "rallyPoints": {"points": [...]}}``. A ``SimpleItem`` carries ``command``,
  ``frame``, ``params`` (7, JSON ``null`` for NaN: param5..7 are latitude, longitude, altitude)
  and ``autoContinue``; a ``ComplexItem`` (a survey, a structure scan) is QGroundControl's own
  and refused with its index. Fence polygons (``polygon``: ``[[lat, lon], ...]``, ``inclusion``)
  become MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION items (param1 the vertex count),
  circles (``circle``: ``{"center": [lat, lon], "radius": m}``) MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
  / _EXCLUSION (param1 the radius), rally points MAV_CMD_NAV_RALLY_POINT; written back the same.
- **``QGC WPL 110``** (``.waypoints``, MAVProxy's and Mission Planner's): a first line ``QGC WPL
  110``, then one tab-separated line per item: index, current, frame, command, param1..4,
  x (lat), y (lon), z (alt), autocontinue. Mission Planner and QGroundControl write the home
  position as item 0 (a NAV_WAYPOINT in MAV_FRAME_GLOBAL, AMSL); MAVProxy saving a PX4 vehicle's
  mission writes its first item there instead. So an item 0 that is a NAV_WAYPOINT in
  MAV_FRAME_GLOBAL is read as the plan's home and not uploaded, any other item 0 is the mission's
  first; written, item 0 is the plan's home (zeros when it has none).

Every item becomes a :class:`RawItem` (the MISSION_ITEM_INT fields; latitude and longitude in
degrees). A file that cannot be read is one :class:`~params.errors.BadInput` line naming the file
and, where there is one, the item: a truncated JSON, a missing field, a NaN coordinate.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from params.errors import BadInput

# MAV_CMD / MAV_FRAME numbers (common.xml)
NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 20, 21, 22
FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION = 5001, 5002
FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION = 5003, 5004
RALLY_POINT = 5100
FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_GLOBAL_RELATIVE_ALT = 0, 1, 3
#: MAV_FRAMEs whose x, y are latitude and longitude
GLOBAL_FRAMES = {0, 3, 5, 6, 10, 11}
MISSION, FENCE, RALLY = 0, 1, 2            #: MAV_MISSION_TYPE
WPL_HEADER = "QGC WPL 110"


@dataclass(frozen=True)
class RawItem:
    """One MISSION_ITEM_INT: ``x``/``y`` latitude/longitude in degrees in a global frame (metres
    in a local one), ``z`` metres; NaN params as the protocol has them."""

    command: int
    frame: int
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    autocontinue: bool = True


@dataclass
class Plan:
    """A mission, a fence and rally points, and the home they were planned about (lat, lon, alt
    AMSL; None when the file has none)."""

    mission: list[RawItem] = field(default_factory=list)
    fence: list[RawItem] = field(default_factory=list)
    rally: list[RawItem] = field(default_factory=list)
    home: tuple[float, float, float] | None = None


def _number(path: str, where: str, value, finite: bool = False) -> float:
    if value is None and not finite:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadInput(f"{path}: {where}: expected a number, got {json.dumps(value)}")
    v = float(value)
    if finite and not math.isfinite(v):
        raise BadInput(f"{path}: {where}: expected a finite number, got {value!r}")
    return v


def _lat_lon(path: str, where: str, pair) -> tuple[float, float]:
    if not isinstance(pair, list) or len(pair) < 2:
        raise BadInput(f"{path}: {where}: expected [latitude, longitude], got {json.dumps(pair)}")
    lat, lon = (_number(path, where, v, finite=True) for v in pair[:2])
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise BadInput(f"{path}: {where}: latitude {lat:g}, longitude {lon:g} is not on Earth")
    return lat, lon


def _checked_position(path: str, where: str, item: RawItem) -> RawItem:
    if item.frame in GLOBAL_FRAMES and item.command not in (NAV_RETURN_TO_LAUNCH,) and (
            not all(math.isfinite(v) for v in (item.x, item.y)) or abs(item.x) > 90 or abs(item.y) > 180):
        if not (item.command == NAV_LAND and item.x == 0 and item.y == 0):
            raise BadInput(f"{path}: {where}: latitude {item.x:g}, longitude {item.y:g} is not a position")
    return item


def _simple_item(path: str, k: int, it) -> RawItem:
    where = f"mission item {k}"
    if not isinstance(it, dict):
        raise BadInput(f"{path}: {where}: expected an object, got {json.dumps(it)[:40]}")
    kind = it.get("type", "SimpleItem")
    if kind != "SimpleItem":
        raise BadInput(f"{path}: {where}: a {kind} ({it.get('complexItemType', '?')}) is QGroundControl's own: "
                       "save the plan with it converted to simple items")
    for key in ("command", "frame", "params"):
        if key not in it:
            raise BadInput(f"{path}: {where}: no {key!r}")
    params = it["params"]
    if not isinstance(params, list) or len(params) != 7:
        raise BadInput(f"{path}: {where}: 'params' must be a list of 7 numbers or nulls")
    p = [_number(path, f"{where} param{i + 1}", v) for i, v in enumerate(params)]
    command = int(_number(path, f"{where} command", it["command"], finite=True))
    frame = int(_number(path, f"{where} frame", it["frame"], finite=True))
    item = RawItem(command, frame, tuple(p[:4]), p[4], p[5], p[6], bool(it.get("autoContinue", True)))
    return _checked_position(path, where, item)


def _fence_items(path: str, fence) -> list[RawItem]:
    if not isinstance(fence, dict):
        raise BadInput(f"{path}: 'geoFence' must be an object")
    out = []
    for k, poly in enumerate(fence.get("polygons", [])):
        where = f"fence polygon {k}"
        vertices = poly.get("polygon") if isinstance(poly, dict) else None
        if not isinstance(vertices, list) or len(vertices) < 3:
            raise BadInput(f"{path}: {where}: a polygon needs at least 3 vertices")
        cmd = FENCE_POLYGON_INCLUSION if poly.get("inclusion", True) else FENCE_POLYGON_EXCLUSION
        for j, v in enumerate(vertices):
            lat, lon = _lat_lon(path, f"{where} vertex {j}", v)
            out.append(RawItem(cmd, FRAME_GLOBAL, (float(len(vertices)), 0.0, 0.0, 0.0), lat, lon, 0.0))
    for k, c in enumerate(fence.get("circles", [])):
        where = f"fence circle {k}"
        circle = c.get("circle") if isinstance(c, dict) else None
        if not isinstance(circle, dict) or "center" not in circle or "radius" not in circle:
            raise BadInput(f"{path}: {where}: expected {{\"circle\": {{\"center\": [lat, lon], \"radius\": m}}}}")
        lat, lon = _lat_lon(path, f"{where} center", circle["center"])
        r = _number(path, f"{where} radius", circle["radius"], finite=True)
        if r <= 0:
            raise BadInput(f"{path}: {where}: the radius must be positive, got {r:g}")
        cmd = FENCE_CIRCLE_INCLUSION if c.get("inclusion", True) else FENCE_CIRCLE_EXCLUSION
        out.append(RawItem(cmd, FRAME_GLOBAL, (r, 0.0, 0.0, 0.0), lat, lon, 0.0))
    return out


def _load_json(path: str):
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise BadInput(f"{path}: not a QGroundControl plan: line {exc.lineno}: {exc.msg}") from None


def read_plan(path: str) -> Plan:
    """A QGroundControl ``.plan`` (module docstring)."""
    data = _load_json(path)
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise BadInput(f"{path}: not a QGroundControl plan (no \"fileType\": \"Plan\")")
    mission = data.get("mission", {})
    if not isinstance(mission, dict) or not isinstance(mission.get("items", []), list):
        raise BadInput(f"{path}: 'mission' must be an object with a list of 'items'")
    plan = Plan([_simple_item(path, k, it) for k, it in enumerate(mission.get("items", []))])
    home = mission.get("plannedHomePosition")
    if home is not None:
        lat, lon = _lat_lon(path, "plannedHomePosition", home)
        plan.home = (lat, lon, _number(path, "plannedHomePosition altitude", home[2], finite=True)
                     if len(home) > 2 else 0.0)
    plan.fence = _fence_items(path, data.get("geoFence", {}))
    points = data.get("rallyPoints", {})
    for k, pt in enumerate(points.get("points", []) if isinstance(points, dict) else []):
        lat, lon = _lat_lon(path, f"rally point {k}", pt)
        alt = _number(path, f"rally point {k} altitude", pt[2], finite=True) if len(pt) > 2 else 0.0
        plan.rally.append(RawItem(RALLY_POINT, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, 0.0), lat, lon, alt))
    return plan


def _json_number(v: float):
    return None if not math.isfinite(v) else v


def plan_json(plan: Plan) -> dict:
    """The QGroundControl plan of ``plan`` (:func:`read_plan` reads it back)."""
    items = [{"type": "SimpleItem", "command": it.command, "frame": it.frame, "autoContinue": it.autocontinue,
              "doJumpId": k + 1, "params": [_json_number(v) for v in (*it.params, it.x, it.y, it.z)]}
             for k, it in enumerate(plan.mission)]
    polygons, circles, k = [], [], 0
    fence = plan.fence
    while k < len(fence):
        it = fence[k]
        if it.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            n = max(1, int(it.params[0]))
            polygons.append({"inclusion": it.command == FENCE_POLYGON_INCLUSION, "version": 1,
                             "polygon": [[v.x, v.y] for v in fence[k:k + n]]})
            k += n
            continue
        if it.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            circles.append({"inclusion": it.command == FENCE_CIRCLE_INCLUSION, "version": 1,
                            "circle": {"center": [it.x, it.y], "radius": it.params[0]}})
        k += 1
    mission = {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
               "items": items, "plannedHomePosition": list(plan.home) if plan.home is not None else [0, 0, 0]}
    return {"fileType": "Plan", "version": 1, "groundStation": "tiltgcs", "mission": mission,
            "geoFence": {"version": 2, "polygons": polygons, "circles": circles},
            "rallyPoints": {"version": 2, "points": [[r.x, r.y, r.z] for r in plan.rally]}}


def read_waypoints(path: str) -> Plan:
    """A ``QGC WPL 110`` file (module docstring): item 0 the home when it is one, the rest the mission."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    if not lines or lines[0].strip() != WPL_HEADER:
        raise BadInput(f"{path}: not a waypoints file (its first line is not {WPL_HEADER!r})")
    plan, rows = Plan(), []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) != 12:
            raise BadInput(f"{path}:{n}: expected 12 tab-separated fields (index, current, frame, command, "
                           f"param1-4, x, y, z, autocontinue), got {len(f)}")
        try:
            index, current, frame, command = (int(v) for v in f[:4])
            values = [float(v) for v in f[4:11]]
            auto = int(f[11])
        except ValueError:
            raise BadInput(f"{path}:{n}: item {f[0]}: a field is not a number") from None
        if index != len(rows):
            raise BadInput(f"{path}:{n}: item {index} out of order (expected {len(rows)})")
        item = RawItem(command, frame, tuple(values[:4]), values[4], values[5], values[6], bool(auto))
        rows.append(_checked_position(path, f"item {index}", item) if index else item)
    if rows and rows[0].command == NAV_WAYPOINT and rows[0].frame == FRAME_GLOBAL:
        home = rows[0]
        plan.home = (home.x, home.y, home.z)
        rows = rows[1:]
    plan.mission = rows
    return plan


def waypoints_text(plan: Plan) -> str:
    """The ``QGC WPL 110`` text of the plan's mission, item 0 its home."""
    home = plan.home or (0.0, 0.0, 0.0)
    rows = [RawItem(NAV_WAYPOINT, FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0), *home), *plan.mission]
    out = [WPL_HEADER]
    for k, it in enumerate(rows):
        vals = [*it.params, it.x, it.y, it.z]
        out.append("\t".join([str(k), "1" if k == 0 else "0", str(it.frame), str(it.command),
                              *(_wpl_number(v) for v in vals), "1" if it.autocontinue else "0"]))
    return "\n".join(out) + "\n"


def _wpl_number(v: float) -> str:
    """A field as the file keeps it: NaN as ``nan``, whole numbers plain, the rest to 1e-8 (a
    latitude's 1 mm)."""
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return str(int(v)) if v == int(v) and abs(v) < 1e15 else f"{v:.8f}".rstrip("0")


def read_plan_file(path: str) -> Plan:
    """A ``.plan`` or ``.waypoints`` file by its name (BadInput for another name)."""
    if path.endswith(".plan"):
        return read_plan(path)
    if path.endswith((".waypoints", ".txt")):
        return read_waypoints(path)
    raise BadInput(f"{path}: a plan is a QGroundControl .plan or a QGC WPL 110 .waypoints file")
