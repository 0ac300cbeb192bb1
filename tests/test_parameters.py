"""Parameter declarations, the parameter set, parameter files and applying values to the flight stack."""

import dataclasses
import inspect
import math

import numpy as np
import pytest

from autopilot.app import build_flight_stack, build_parser
from autopilot.control import registered
from autopilot.modes import CommanderConfig
from autopilot.parameters import Parameters
from params.parameters import (ParameterError, load_parameter_specs, read_parameter_file,
                               write_parameter_file)


def test_declarations_are_valid_and_match_the_code_defaults(tiltarm):
    """The stack's declarations match CommanderConfig; every registered law's declared defaults
    match its constructor's (read off the law's own classes: no list kept here)."""
    groups = load_parameter_specs()
    cfg = CommanderConfig()
    for s in groups["commander"]:
        assert len(s.name) <= 16
        assert getattr(cfg, s.field) == pytest.approx(s.default), s.name
    assert not [g for g in groups if g.startswith("controller")]       # laws declare theirs beside them
    laws = registered()
    assert {"geometric", "fl", "loopshaping"} <= set(laws)
    for name, info in laws.items():
        assert info.parameters, f"{name} declares no parameter"
        sig = {}
        for c in info.cls.__mro__:
            if "__init__" in c.__dict__:
                for k, p in inspect.signature(c.__init__).parameters.items():
                    sig.setdefault(k, p.default)
        for s in info.parameters:
            assert s.group == f"controller.{name}" and s.kind == "controller" and len(s.name) <= 16
            d = sig[s.field]
            assert (d[s.index] if s.index is not None else d) == pytest.approx(s.default), (name, s.name)


def test_a_law_may_not_take_a_flight_stack_parameter_name(tiltarm):
    from autopilot.control import Param, control_law, load_law  # noqa: F401

    specs = registered()["geometric"].parameters
    with pytest.raises(ParameterError, match="MPC_XY_CRUISE is one of the flight stack's"):
        clash = [dataclasses.replace(specs[0], name="MPC_XY_CRUISE")]
        Parameters(clash, tiltarm)


def test_values_are_checked_and_a_refusal_changes_nothing(tiltarm):
    ps = Parameters(registered()["geometric"].parameters, tiltarm)
    assert ps.values["AF_MASS"] == pytest.approx(tiltarm.mass_kg)
    assert ps.values["AF_IYY"] == pytest.approx(np.asarray(tiltarm.inertia_kg_m2)[1, 1])
    for bad, why in [(5000.0, "out of range"), (math.nan, "not finite"), ("3", "not a number"), (True, "not a number")]:
        with pytest.raises(ParameterError, match=why):
            ps.set("GEO_KP", bad)
    assert ps.values["GEO_KP"] == 12.0
    with pytest.raises(ParameterError, match="not an integer"):
        ps.set("NAV_DLL_ACT", 1.5)
    with pytest.raises(ParameterError, match="unknown parameter"):
        ps.set("NO_SUCH", 1.0)
    assert ps.set("NAV_DLL_ACT", 1) == 1.0 and ps.commander_config().gcs_loss_action == 1
    ps.set("AF_IXX", 0.05)
    af = ps.belief_airframe(tiltarm)
    assert np.asarray(af.inertia_kg_m2)[0, 0] == 0.05 and np.asarray(af.inertia_kg_m2)[1, 1] == pytest.approx(
        np.asarray(tiltarm.inertia_kg_m2)[1, 1])
    fl = Parameters(registered()["fl"].parameters, tiltarm)
    assert fl.controller_options()["position_roots"] == (-0.3, -0.5, -1.5)


def test_parameter_files_round_trip_atomically(tmp_path):
    p = tmp_path / "v.params"
    write_parameter_file(p, {"GEO_KP": 10.5, "NAV_DLL_ACT": 1.0})
    assert read_parameter_file(p) == {"GEO_KP": 10.5, "NAV_DLL_ACT": 1.0}
    assert sorted(x.name for x in tmp_path.iterdir()) == ["v.params"]           # no temporary left
    (tmp_path / "bad.params").write_text("GEO_KP ten\n")
    with pytest.raises(ParameterError, match="not a number"):
        read_parameter_file(tmp_path / "bad.params")
    with pytest.raises(ParameterError, match="expected 'NAME VALUE'"):
        (tmp_path / "bad2.params").write_text("GEO_KP\n")
        read_parameter_file(tmp_path / "bad2.params")


def FlightStack(airframe, controller, hil, params_file):
    """The flight-control process as ``python -m autopilot`` builds it (its core and shell)."""
    return build_flight_stack(build_parser().parse_args(["--airframe", airframe, "--controller", controller,
                                                         "--hil", hil, "--params", params_file]))


def test_the_flight_stack_applies_parameters(tmp_path):
    pfile = tmp_path / "vehicle.params"
    shell = FlightStack("tiltarm", "geometric", "udpout:127.0.0.1:45999", params_file=str(pfile))
    fs = shell.core
    try:
        assert fs.set_parameter("GEO_KP", 10.0) == "" and fs.ctrl.kp == 10.0
        assert fs.set_parameter("MPC_LAND_SPEED", 0.8) == "" and fs.commander.cfg.land_speed == 0.8
        assert "out of range" in fs.set_parameter("GEO_KP", -1.0) and fs.ctrl.kp == 10.0
        assert fs.set_parameter("AF_MASS", 2.0) == "" and fs.af.mass_kg == 2.0 and fs.ctrl.mass == 2.0
        kt0, trim0 = fs.airframe_file.rotors[0].thrust_coef_n_s2, fs.alloc.trim.rotor_speed_rad_s[0]
        assert fs.set_parameter("AF_KT_SCALE", 1.21) == ""
        assert fs.af.rotors[0].thrust_coef_n_s2 == pytest.approx(1.21 * kt0)
        assert fs.alloc.trim.rotor_speed_rad_s[0] == pytest.approx(trim0 / 1.1, rel=1e-9)   # Omega ~ 1/sqrt(Kt)
        assert shell.gcs.save_parameters().ok and read_parameter_file(pfile)["GEO_KP"] == 10.0
        fs.commander.mode = fs.commander.mode.IDLE                   # armed: belief values are locked
        assert "only while disarmed" in fs.set_parameter("AF_MASS", 1.5) and fs.af.mass_kg == 2.0
    finally:
        shell.close()
    shell2 = FlightStack("tiltarm", "geometric", "udpout:127.0.0.1:45999", params_file=str(pfile))
    fs2 = shell2.core
    try:
        assert fs2.ctrl.kp == 10.0 and fs2.commander.cfg.land_speed == 0.8 and fs2.af.mass_kg == 2.0
    finally:
        shell2.close()
    pfile.write_text("GEO_KP 9999\n")
    with pytest.raises(ParameterError, match="out of range"):
        FlightStack("tiltarm", "geometric", "udpout:127.0.0.1:45999", params_file=str(pfile))
