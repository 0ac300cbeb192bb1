"""`tiltsitl run`'s PX4 defaults and instances, and `tiltsitl logs`, without starting a process:
the links chosen, the options an instance of --count gets, the run folders."""

import json

import pytest

from autopilot.geodesy import geodetic_to_local
from sim.cli.main import build_parser, main as tiltsitl
from sim.cli.run import instance_options, links_of, world_options, run_folder


def run_args(*argv):
    return build_parser().parse_args(["run", *argv])


def test_px4_links_by_default_without_a_scenario_none_with_one():
    assert links_of(run_args(), 0) == [("gcs", "udpout:127.0.0.1:14550"), ("api", "udpout:127.0.0.1:14540")]
    assert links_of(run_args("-i", "3"), 3) == [("gcs", "udpout:127.0.0.1:14550"), ("api", "udpout:127.0.0.1:14543")]
    assert links_of(run_args("--no-api"), 0) == [("gcs", "udpout:127.0.0.1:14550")]
    assert links_of(run_args("--scenario", "hover"), 0) == []
    assert links_of(run_args("--scenario", "hover", "--gcs", "udpout:127.0.0.1:9000"), 0) == [
        ("gcs", "udpout:127.0.0.1:9000")]
    with pytest.raises(ValueError, match="--no-api and --api contradict"):
        links_of(run_args("--no-api", "--api", "udpout:127.0.0.1:9000"), 0)


def test_an_instance_of_count_gets_its_home_seed_and_parameter_file():
    args = run_args("--count", "3", "--spacing", "4", "--seed", "7", "--home", "-33.8688,151.2093,58,90",
                    "--wind", "-2,1,0", "--params", "p.txt")
    opts = instance_options(args, 2)
    assert opts[opts.index("--seed") + 1] == "9"                       # SEED + N
    home = next(o for o in opts if o.startswith("--home="))[len("--home="):].split(",")
    lat, lon, alt, yaw = (float(v) for v in home)
    ned = geodetic_to_local(int(round(lat * 1e7)), int(round(lon * 1e7)), int(alt * 1000), (-33.8688, 151.2093, 58.0))
    assert ned == pytest.approx([0.0, 8.0, 0.0], abs=0.02) and yaw == 90.0    # 2 x 4 m to the east
    assert "--wind=-2.0,1.0,0.0" in opts and opts[opts.index("--params") + 1] == "p.txt-i2"
    # every forwarded option parses as tiltsitl run's own (a negative latitude or wind included)
    again = build_parser().parse_args(["run", "-i", "2", *opts])
    assert again.home[:2] == pytest.approx((lat, lon)) and again.wind == (-2.0, 1.0, 0.0)
    assert again.spin_us is None                        # not given: each instance places itself
    spun = instance_options(run_args("--count", "2", "--spin-us", "0"), 1)
    assert build_parser().parse_args(["run", "-i", "1", *spun]).spin_us == 0.0


def test_spin_us_out_of_range_is_a_usage_error(capsys):
    for bad in ("-1", "200000", "nan"):
        with pytest.raises(SystemExit) as e:
            build_parser().parse_args(["run", "--spin-us", bad])
        assert e.value.code == 2
    assert "--spin-us" in capsys.readouterr().err


def test_world_options_reach_both_processes():
    sim, ap, start_q = world_options(run_args("--home", "47.0,8.0,400,-90", "--position", "gps", "--gusts", "1.5",
                                               "--battery-capacity", "0.5", "-i", "1"), 1)
    assert "--home=47.0,8.0,400.0" in sim and sim[sim.index("--gusts") + 1] == "1.5"
    assert sim[sim.index("--battery-capacity") + 1] == "0.5" and sim[sim.index("--position") + 1] == "gps"
    assert ap[ap.index("--sysid") + 1] == "2" and "--gps-origin=47.0,8.0,400.0" not in ap   # no scenario
    assert start_q == pytest.approx((2 ** -0.5, 0.0, 0.0, -(2 ** -0.5)))                    # yaw -90 deg
    _, ap, _ = world_options(run_args("--scenario", "eight", "--home", "47.0,8.0,400"), 0)
    assert "--gps-origin=47.0,8.0,400.0" in ap


def test_run_folders_are_dated_and_never_reused(tmp_path):
    a = run_folder(str(tmp_path), "2026-12-18/10-11-12", None)
    b = run_folder(str(tmp_path), "2026-12-18/10-11-12", None)
    c = run_folder(str(tmp_path), "2026-12-18/10-11-12", 3)
    assert [p[len(str(tmp_path)) + 1:] for p in (a, b, c)] == ["2026-12-18/10-11-12", "2026-12-18/10-11-12-2",
                                                               "2026-12-18/10-11-12-i3"]


def test_tiltsitl_logs_lists_runs_and_says_which_have_no_record(tmp_path, capsys):
    done = run_folder(str(tmp_path), "2026-12-18/10-00-00", None)
    (tmp_path / "2026-12-18" / "10-00-00" / "run.json").write_text(json.dumps(
        {"instance": 0, "sysid": 1, "airframe": "tiltarm", "controller": "geometric", "scenario": "eight",
         "exit_code": 0, "simulated_s": 45.0}))
    (tmp_path / "2026-12-18" / "10-00-00" / "gcs.tlog").write_bytes(b"x" * 2500)
    killed = run_folder(str(tmp_path), "2026-12-18/11-00-00", None)
    (tmp_path / "2026-12-18" / "11-00-00" / "api.tlog.part").write_bytes(b"x" * 10)
    assert tiltsitl(["logs", "--log-dir", str(tmp_path), "--json"]) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert [r["folder"] for r in runs] == [done, killed]
    assert runs[0]["files"] == {"gcs.tlog": 2500} and runs[0]["simulated_s"] == 45.0
    assert runs[1]["exit_code"] is None and runs[1]["files"] == {"api.tlog.part": 10}
    assert tiltsitl(["logs", "--log-dir", str(tmp_path), "-n", "1"]) == 0
    out = capsys.readouterr().out
    assert "11-00-00" in out and "no run.json: running or killed" in out and "10-00-00" not in out
