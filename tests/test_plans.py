"""Plan files (``gcs.plans``): QGroundControl's .plan and QGC WPL 110 .waypoints read into the
items MAVLink carries, written back to the same numbers, and refused on one line that names the
file and the item when they cannot be read."""

from __future__ import annotations

import json
import math

import pytest

from gcs.plans import (FENCE_CIRCLE_EXCLUSION, FENCE_POLYGON_INCLUSION, FRAME_GLOBAL_RELATIVE_ALT, NAV_TAKEOFF,
                       NAV_WAYPOINT, RALLY_POINT, Plan, RawItem, plan_json, read_plan, read_plan_file, read_waypoints,
                       waypoints_text)
from params.errors import BadInput

HOME = [47.397742, 8.545594, 488.0]


def _qgc_plan() -> dict:
    """A plan as QGroundControl saves one: take-off, two waypoints, return; a fence polygon and an
    exclusion circle; one rally point."""
    def item(k, cmd, lat, lon, alt, p1=0, p4=None):
        return {"AMSLAltAboveTerrain": None, "Altitude": alt, "AltitudeMode": 1, "autoContinue": True,
                "command": cmd, "doJumpId": k, "frame": 3, "params": [p1, 0, 0, p4, lat, lon, alt],
                "type": "SimpleItem"}
    return {"fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
            "mission": {"cruiseSpeed": 15, "firmwareType": 12, "hoverSpeed": 5, "vehicleType": 2, "version": 2,
                        "plannedHomePosition": HOME,
                        "items": [item(1, 22, 47.397742, 8.545594, 3.0), item(2, 16, 47.397787, 8.545594, 3.0),
                                  item(3, 16, 47.397787, 8.545660, 3.0, p4=90.0),
                                  {"autoContinue": True, "command": 20, "doJumpId": 4, "frame": 2,
                                   "params": [0, 0, 0, 0, 0, 0, 0], "type": "SimpleItem"}]},
            "geoFence": {"version": 2,
                         "polygons": [{"inclusion": True, "version": 1,
                                       "polygon": [[47.3979, 8.5454], [47.3979, 8.5458], [47.3976, 8.5458],
                                                   [47.3976, 8.5454]]}],
                         "circles": [{"inclusion": False, "version": 1,
                                      "circle": {"center": [47.39775, 8.54570], "radius": 3.5}}]},
            "rallyPoints": {"version": 2, "points": [[47.3978, 8.5456, 10.0]]}}


def test_a_qgroundcontrol_plan_reads_into_mavlink_items(tmp_path):
    path = tmp_path / "m.plan"
    path.write_text(json.dumps(_qgc_plan()))
    plan = read_plan(str(path))
    assert plan.home == tuple(HOME)
    assert [(i.command, i.frame) for i in plan.mission] == [(22, 3), (16, 3), (16, 3), (20, 2)]
    first = plan.mission[0]
    assert (first.command, first.frame, first.params[:3], first.x, first.y, first.z) == (
        NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0), 47.397742, 8.545594, 3.0)
    assert math.isnan(plan.mission[0].params[3]) and plan.mission[2].params[3] == 90.0   # null -> NaN
    assert [i.command for i in plan.fence] == [FENCE_POLYGON_INCLUSION] * 4 + [FENCE_CIRCLE_EXCLUSION]
    assert all(i.params[0] == 4 for i in plan.fence[:4]) and plan.fence[4].params[0] == 3.5
    assert (plan.fence[2].x, plan.fence[2].y) == (47.3976, 8.5458)
    assert plan.rally == [RawItem(RALLY_POINT, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, 0.0), 47.3978, 8.5456, 10.0)]


def _same(a: Plan, b: Plan) -> None:
    for xs, ys in ((a.mission, b.mission), (a.fence, b.fence), (a.rally, b.rally)):
        assert len(xs) == len(ys)
        for x, y in zip(xs, ys):
            assert (x.command, x.frame, x.autocontinue) == (y.command, y.frame, y.autocontinue)
            for u, v in zip((*x.params, x.x, x.y, x.z), (*y.params, y.x, y.y, y.z)):
                assert (math.isnan(u) and math.isnan(v)) or u == pytest.approx(v, abs=1e-8)


def test_plans_and_waypoints_files_are_written_back_to_the_same_items(tmp_path):
    path = tmp_path / "m.plan"
    path.write_text(json.dumps(_qgc_plan()))
    plan = read_plan(str(path))
    again = tmp_path / "again.plan"
    again.write_text(json.dumps(plan_json(plan)))
    back = read_plan(str(again))
    _same(plan, back)
    assert back.home == plan.home
    wpl = tmp_path / "m.waypoints"
    wpl.write_text(waypoints_text(plan))
    lines = wpl.read_text().splitlines()
    assert lines[0] == "QGC WPL 110" and lines[1].split("\t")[:4] == ["0", "1", "0", "16"]    # item 0: home
    assert lines[1].split("\t")[8:11] == ["47.397742", "8.545594", "488"]
    w = read_waypoints(str(wpl))
    assert w.home == tuple(HOME) and w.fence == [] and w.rally == []
    _same(Plan(plan.mission), Plan(w.mission))
    _same(read_plan_file(str(wpl)), w)


def test_a_waypoints_file_saved_by_mavproxy_from_a_px4_vehicle_has_no_home(tmp_path):
    path = tmp_path / "px4.waypoints"
    path.write_text("QGC WPL 110\n"
                    "0\t1\t3\t22\t0\t0\t0\tnan\t47.397742\t8.545594\t3\t1\n"
                    "1\t0\t3\t16\t0\t0\t0\tnan\t47.397787\t8.545594\t3\t1\n")
    plan = read_waypoints(str(path))
    assert plan.home is None and [i.command for i in plan.mission] == [22, 16]      # its first item kept


def test_a_mission_planner_waypoints_file(tmp_path):
    path = tmp_path / "mp.waypoints"
    path.write_text("QGC WPL 110\n"
                    "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.000000\t1\n"
                    "1\t0\t3\t22\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t47.39774200\t8.54559400\t3\t1\n"
                    "2\t0\t3\t16\t0\t0\t0\t0\t47.3977870\t8.5456600\t3.000000\t1\n"
                    "3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1\n")
    plan = read_waypoints(str(path))
    assert plan.home == (47.397742, 8.545594, 488.0)
    assert [(i.command, i.x, i.y, i.z) for i in plan.mission] == [(22, 47.397742, 8.545594, 3.0),
                                                                  (NAV_WAYPOINT, 47.397787, 8.54566, 3.0),
                                                                  (21, 0.0, 0.0, 0.0)]


@pytest.mark.parametrize("name, text, says", [
    ("cut.plan", '{"fileType": "Plan", "mission": {"items": [', "not a QGroundControl plan: line 1"),
    ("other.plan", '{"fileType": "Fence"}', 'no "fileType": "Plan"'),
    ("noparams.plan", '{"fileType": "Plan", "mission": {"items": [{"command": 16, "frame": 3}]}}',
     "mission item 0: no 'params'"),
    ("survey.plan", '{"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem", "complexItemType": '
                    '"survey"}]}}', "mission item 0: a ComplexItem (survey) is QGroundControl's own"),
    ("nanlat.plan", '{"fileType": "Plan", "mission": {"items": [{"command": 16, "frame": 3, "params": '
                    '[0, 0, 0, 0, null, 8.5, 3]}]}}', "mission item 0: latitude nan, longitude 8.5 is not a position"),
    ("fence.plan", '{"fileType": "Plan", "geoFence": {"polygons": [{"polygon": [[47, 8], [47.1, 8]]}]}}',
     "fence polygon 0: a polygon needs at least 3 vertices"),
    ("circle.plan", '{"fileType": "Plan", "geoFence": {"circles": [{"circle": {"center": [47, 8], "radius": -1}}]}}',
     "fence circle 0: the radius must be positive"),
    ("short.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t488\t1\n1\t0\t3\t16\t0\t0\t0\n",
     "short.waypoints:3: expected 12 tab-separated fields"),
    ("text.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\tx\t1\n", ":2: item 0: a field is not a number"),
    ("order.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t488\t1\n2\t0\t3\t16\t0\t0\t0\t0\t47\t8\t3\t1\n",
     ":3: item 2 out of order (expected 1)"),
    ("header.waypoints", "QGC WPL 100\n", "its first line is not 'QGC WPL 110'"),
    ("mission.kml", "<kml/>", "a plan is a QGroundControl .plan or a QGC WPL 110 .waypoints file"),
])
def test_a_file_that_cannot_be_read_is_one_line_naming_the_file_and_item(tmp_path, name, text, says):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(BadInput) as info:
        read_plan_file(str(path))
    msg = str(info.value)
    assert says in msg and "\n" not in msg and (name in msg or msg.startswith(str(path)))


def test_tiltgcs_refuses_a_bad_plan_before_it_opens_a_link(tmp_path, capsys):
    from gcs.cli import main as gcs_main

    path = tmp_path / "cut.plan"
    path.write_text('{"fileType": "Plan", "mission": {"items": [{"command": 16')
    assert gcs_main(["--url", "udpin:127.0.0.1:1", "--timeout", "0.1", "mission", "upload", str(path)]) == 2
    err = capsys.readouterr().err
    assert "cut.plan: not a QGroundControl plan" in err and "Traceback" not in err and "timed out" not in err
