"""The tiltsitl command line: airframe show/list, demo, errors and --help."""

import json

import numpy as np
import pytest

from sim.cli import main


def run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_airframe_show_json_contract(capsys):
    rc, out, _ = run(capsys, "airframe", "show", "tiltarm", "--json")
    assert rc == 0
    rep = json.loads(out)
    for key in ("name", "mass_kg", "inertia_kg_m2", "hover", "effectiveness", "allocation",
                "virtual_inputs", "rank", "condition"):
        assert key in rep
    assert rep["name"] == "tiltarm" and rep["mass_kg"] == 1.9
    assert np.array(rep["inertia_kg_m2"]).shape == (3, 3)
    assert set(rep["hover"]) == {"rotor_speed_rad_s", "throttle_pct", "tilt_rad"}
    np.testing.assert_allclose(rep["hover"]["rotor_speed_rad_s"], 435.06, atol=0.05)
    np.testing.assert_allclose(rep["hover"]["throttle_pct"], 58.79, atol=0.02)
    assert rep["hover"]["tilt_rad"] == [0.0] * 4
    e = np.array(rep["effectiveness"])
    a = np.array(rep["allocation"])
    assert e.shape == (6, 8) and a.shape == (8, 6) and len(rep["virtual_inputs"]) == 8
    np.testing.assert_allclose(e @ a, np.eye(6), atol=1e-12)
    assert rep["rank"] == 6 and rep["condition"] == pytest.approx(5.143, abs=1e-3)


def test_airframe_show_tandem_text(capsys):
    rc, out, _ = run(capsys, "airframe", "show", "tandem")
    assert rc == 0
    assert "rank 5 of 6" in out and "under-actuated" in out
    assert "small_left" in out and "4.893" in out        # small rotors at 110 rad/s = 4.893 %


def test_unknown_airframe_exits_2_and_lists_known(capsys):
    rc, _, err = run(capsys, "airframe", "show", "octo")
    assert rc == 2
    assert "unknown airframe 'octo'" in err and "tandem, tiltarm" in err


def test_bad_file_exits_2(capsys, tmp_path):
    bad = tmp_path / "x.toml"
    bad.write_text("name = 3\n")
    rc, _, err = run(capsys, "airframe", "show", str(bad))
    assert rc == 2 and "x.toml: key 'name': must be a string" in err


def test_airframe_list(capsys):
    rc, out, _ = run(capsys, "airframe", "list")
    assert rc == 0 and [line.split()[0] for line in out.splitlines()[:3]] == ["quadx", "tandem", "tiltarm"]


def test_demo_json(capsys, tmp_path):
    path = tmp_path / "demo.json"
    rc, out, _ = run(capsys, "demo", "--in-process", "--json-out", str(path))
    assert rc == 0 and "result: OK" in out
    res = json.loads(path.read_text())
    assert res["ok"] and res["pos_err_max_m"] < 0.01 and res["final_z_m"] == 0.0
    assert res["sim_time_s"] == pytest.approx(40.0)


def test_demo_refuses_underactuated(capsys):
    rc, _, err = run(capsys, "demo", "--in-process", "--airframe", "tandem")
    assert rc == 2 and "rank 5" in err


@pytest.mark.parametrize("argv", [["--help"], ["airframe", "--help"], ["airframe", "show", "--help"],
                                  ["airframe", "list", "--help"], ["demo", "--help"]])
def test_help(capsys, argv):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 0
    assert "usage: tiltsitl" in capsys.readouterr().out


def test_no_command_is_usage_error(capsys):
    assert main([]) == 2                                 # main returns the code (--help still exits 0)
