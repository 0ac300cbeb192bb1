"""Module boundaries (brief: layout rules) checked on the source, plus README/CI consistency."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = {"autopilot", "sim", "gcs", "params"}
#: the physics and its process: from the flight stack only the rotation maths, the geodesy and the
#: MAVLink contract; from sim only each other
PHYSICS = {"sim/app.py", "sim/__main__.py", "sim/process.py", "sim/config.py", "sim/dynamics.py", "sim/model.py",
           "sim/sensors.py", "sim/world.py", "sim/trim.py", "sim/gnss.py", "sim/battery.py", "sim/wind.py",
           "sim/faults.py"}
#: the physics' process shell: of the physics, only these speak MAVLink (the rest is maths)
PHYSICS_SHELL = {"sim/app.py", "sim/__main__.py", "sim/process.py", "sim/config.py"}
#: of the flight stack, the only modules that import the MAVLink layer: the layer itself and the
#: flight-control process shell with its flight log, which writes PX4's numbers (nav states,
#: severities) as PX4's logger does (the core - modes, navigation, core.py ... - knows no wire format)
WIRE_HOMES = ("autopilot/mavlink/", "autopilot/app.py", "autopilot/__main__.py", "autopilot/logger.py")
#: where pymavlink may be imported: the MAVLink contract, the ground station's link, benchmarks
PYMAVLINK_HOMES = ("autopilot/mavlink/", "gcs/link.py", "bench/",
                   "gcs/mavproxy_px4modes.py")     # a MAVProxy plugin: it mends pymavlink inside MAVProxy
#: what gcs/ may import from the flight stack
GCS_ALLOWED = ("autopilot.rotation", "autopilot.mavlink", "autopilot.references", "autopilot.trajectory",
               "autopilot.messages", "autopilot.jet")


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def sources(pkg: str):
    return sorted((ROOT / pkg).rglob("*.py"))


@pytest.mark.parametrize("pkg", sorted(PROJECT))
def test_package_has_sources(pkg):
    assert sources(pkg), pkg


def test_autopilot_never_imports_sim_or_gcs():
    for path in sources("autopilot"):
        bad = {n for n in imports_of(path) if n.split(".")[0] in {"sim", "gcs"}}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_params_depends_on_nothing_of_the_project():
    for path in sources("params"):
        bad = {n for n in imports_of(path) if n.split(".")[0] in PROJECT - {"params"}}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_only_gcs_imports_rerun_and_nobody_imports_gcs():
    for pkg in ("autopilot", "sim", "params"):
        for path in sources(pkg):
            names = imports_of(path)
            assert not {n for n in names if n.split(".")[0] in {"rerun", "gcs"}}, path


def _imports_mavlink(names: set[str], path: Path) -> bool:
    """``import autopilot.mavlink...``, ``from autopilot.mavlink... import`` or ``from autopilot import mavlink``."""
    if any(n == "autopilot.mavlink" or n.startswith("autopilot.mavlink.") for n in names):
        return True
    tree = ast.parse(path.read_text(), filename=str(path))
    return any(isinstance(node, ast.ImportFrom) and node.module == "autopilot" and node.level == 0
               and any(a.name == "mavlink" for a in node.names) for node in ast.walk(tree))


def test_the_core_knows_no_wire_format():
    """No module of the flight stack outside the MAVLink layer and the process shell
    imports ``autopilot.mavlink``: the modes return their own ``Outcome``/``Severity``/``Mode``,
    which ``autopilot.mavlink.px4`` maps to MAV_RESULT, MAV_SEVERITY and PX4 custom modes; the
    geodesy is maths (``autopilot.geodesy``). And ``px4.py`` imports nothing of the project, so
    the ground station reads its tables without loading the flight core."""
    for path in sources("autopilot"):
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith(WIRE_HOMES):
            continue
        assert not _imports_mavlink(imports_of(path), path), f"{rel} imports the MAVLink layer"
    px4 = imports_of(ROOT / "autopilot" / "mavlink" / "px4.py")
    assert not {n for n in px4 if n.split(".")[0] in PROJECT}, f"autopilot/mavlink/px4.py imports {px4}"
    assert not (ROOT / "autopilot" / "mavlink" / "geodetic.py").exists(), "the geodesy is autopilot/geodesy.py"


def test_physics_uses_only_rotation_maths_geodesy_and_the_mavlink_contract():
    """The physics takes from the flight stack the rotation maths, the geodesy and, in its process
    shell only (:data:`PHYSICS_SHELL`), the MAVLink codecs and shell helpers: the world, the GNSS
    receiver and the rest of the maths import no ``autopilot.mavlink`` (the geodesy is not wire)."""
    for rel in PHYSICS:
        names = imports_of(ROOT / rel)
        flight = {n for n in names if n.split(".")[0] == "autopilot"}
        maths = {"autopilot.rotation", "autopilot.geodesy"}
        bad = {n for n in flight if n not in maths and not n.startswith("autopilot.mavlink")}
        assert not bad, f"{rel} imports {bad}"
        if rel not in PHYSICS_SHELL:
            assert not _imports_mavlink(names, ROOT / rel), f"{rel} (physics maths) imports the MAVLink layer"
        tooling = {n for n in names if n.split(".")[0] == "sim" and n.replace(".", "/") + ".py" not in PHYSICS}
        assert not tooling, f"{rel} imports the in-process tooling {tooling}"


def test_dask_is_an_extra_imported_only_by_the_campaign_engines_when_used():
    """``tiltsitl[dask]`` is optional: only ``sim/campaign/engines.py`` imports dask or distributed,
    and only inside the function that runs that engine (nothing fails to import without it)."""
    for pkg in ("autopilot", "sim", "gcs", "params"):
        for path in sources(pkg):
            rel = path.relative_to(ROOT).as_posix()
            tree = ast.parse(path.read_text(), filename=str(path))
            names = imports_of(path)
            uses = {n for n in names if n.split(".")[0] in {"dask", "distributed"}}
            if rel != "sim/campaign/engines.py":
                assert not uses, f"{rel} imports {uses}"
                continue
            top = set()
            for node in tree.body:
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    top |= {a.name for a in node.names} | ({node.module} if isinstance(node, ast.ImportFrom) else set())
            assert not {n for n in top if n and n.split(".")[0] in {"dask", "distributed"}}, top


def test_only_the_mavlink_homes_import_pymavlink():
    for pkg in ("autopilot", "sim", "gcs", "params", "bench"):
        for path in sources(pkg):
            rel = path.relative_to(ROOT).as_posix()
            if rel.startswith(PYMAVLINK_HOMES):
                continue
            bad = {n for n in imports_of(path) if n.split(".")[0] == "pymavlink"}
            assert not bad, f"{rel} imports {bad}: use autopilot.mavlink (or gcs.link)"


def test_gcs_takes_from_the_flight_stack_only_maths_references_and_the_mavlink_contract():
    for path in sources("gcs"):
        for n in imports_of(path):
            if n.split(".")[0] == "autopilot":
                assert n.startswith(GCS_ALLOWED), f"{path.relative_to(ROOT)} imports {n}"


def test_no_private_names_imported_across_modules():
    for pkg in sorted(PROJECT) + ["tests", "bench"]:
        for path in sources(pkg):
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in PROJECT:
                    private = [a.name for a in node.names if a.name.startswith("_")]
                    assert not private, f"{path.relative_to(ROOT)} imports {private} from {node.module}"


#: maths and tables that exist once: (name defined, the one module allowed to define it)
ONCE = {
    "quat_to_rot": "autopilot/rotation.py", "rot_to_quat": "autopilot/rotation.py",
    "euler_to_rot": "autopilot/rotation.py", "rot_to_euler": "autopilot/rotation.py",
    "euler_to_quat": "autopilot/rotation.py", "rotation_angle": "autopilot/rotation.py",
    "quat_mul": "autopilot/rotation.py", "quat_exp": "autopilot/rotation.py",
    "rotvec_to_rot": "autopilot/rotation.py", "hat": "autopilot/rotation.py", "vee": "autopilot/rotation.py",
    "local_to_geodetic": "autopilot/geodesy.py", "geodetic_to_local": "autopilot/geodesy.py",
    "custom_mode_of": "autopilot/mavlink/px4.py", "mav_result": "autopilot/mavlink/px4.py",
    "mav_severity": "autopilot/mavlink/px4.py", "Outcome": "autopilot/modes/base.py",
    "Severity": "autopilot/modes/base.py",
    "parse_endpoint": "autopilot/mavlink/endpoints.py", "ActuatorMap": "autopilot/mavlink/hil.py",
    "Framer": "autopilot/mavlink/wire.py", "FrameParser": "autopilot/mavlink/wire.py",
    "Layout": "autopilot/mavlink/wire.py", "HilParser": "autopilot/mavlink/hil.py",
    "mode_name": "autopilot/mavlink/px4.py", "free_udp_port": "autopilot/mavlink/shell.py",
    "free_port": "tests/sitl_helpers.py",      # the tests' ports: a block per xdist worker
    "TomlTable": "params/tables.py", "load_inertia_sets": "params/campaign.py",
    "truth_airframe": "sim/campaign/flight.py", "fly_plan": "sim/campaign/flight.py",
    "TiltsitlError": "params/errors.py", "BadInput": "params/errors.py", "command_failed": "params/errors.py",
    "save_traceback": "params/errors.py",
}


def test_each_maths_helper_codec_and_table_is_defined_once():
    seen: dict[str, list[str]] = {}
    for pkg in sorted(PROJECT) + ["tests", "bench"]:
        for path in sources(pkg):
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in tree.body:
                if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name in ONCE:
                    seen.setdefault(node.name, []).append(path.relative_to(ROOT).as_posix())
    for name, where in seen.items():
        assert where == [ONCE[name]], f"{name} is defined in {where}"
    # the per-sample HIL messages have one codec, the struct codec (autopilot.mavlink.wire, used
    # by autopilot.mavlink.hil): pymavlink's encoders of them only in the bare-library ceiling (and
    # the tests that use pymavlink as the reference); the MAVLink 2 CRC and framing only in wire.py
    for pkg in ("autopilot", "sim", "gcs", "bench"):
        for path in sources(pkg):
            rel = path.relative_to(ROOT).as_posix()
            text = path.read_text()
            for codec in ("hil_sensor_encode", "hil_state_quaternion_encode", "hil_actuator_controls_encode",
                          "odometry_encode"):
                assert codec not in text or rel == "autopilot/mavlink/ceiling.py", f"{rel}: {codec}"
            assert "mcrf4xx" not in text or rel == "autopilot/mavlink/wire.py", f"{rel}: a second MAVLink framing"
            magic = [n for n in ast.walk(ast.parse(text)) if isinstance(n, ast.Constant) and n.value == 21196]
            assert not magic or rel == "autopilot/mavlink/px4.py", f"{rel}: FORCE_DISARM written again"


def _is_exempt(fn: ast.FunctionDef) -> bool:
    """numba kernels and argparse builders may be long (they are one flat list of steps)."""
    decos = " ".join(ast.unparse(d) for d in fn.decorator_list)
    return "njit" in decos or "jit" in decos or "parser" in fn.name or fn.name.startswith("register")


def test_no_function_over_80_lines():
    long = []
    for pkg in sorted(PROJECT):
        for path in sources(pkg):
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _is_exempt(node):
                    n = node.end_lineno - node.lineno + 1
                    if n > 80:
                        long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, long


#: modules that read the calendar for a name, never for logic
#: where the wall clock may be read, the expression allowed there, and why
WALL_CLOCK_NAMES = {
    "sim/cli/run.py": ("datetime.datetime.now().strftime",
                       "the run folder logs/YYYY-MM-DD/HH-MM-SS (PX4's log folders are dated too)"),
    "autopilot/app.py": ("timestamp_of(time.time())",
                         "MAVLink 2 signing's start timestamp is wall time by the protocol's definition"),
}


def test_no_global_rng_or_wall_clock_in_logic():
    pattern = re.compile(r"np\.random\.(rand|randn|random|seed|uniform|normal)\(|time\.time\(|datetime\.now")
    for pkg in ("autopilot", "sim", "params"):
        for path in sources(pkg):
            text = path.read_text()
            allowed = WALL_CLOCK_NAMES.get(str(path.relative_to(ROOT)))
            if allowed is not None:
                assert allowed[0] in text, f"{path.relative_to(ROOT)}: the allowed {allowed[0]} is gone: update"
                text = text.replace(allowed[0], "")
            assert not pattern.search(text), f"{path.relative_to(ROOT)}: global RNG or wall clock"


#: an error told apart by its message: ``"not simulated" in str(exc)`` (the kind is a type, ``params.errors``)
MESSAGE_CLASSIFICATION = re.compile(r"\bin\s+str\(\s*(exc|e|err|error|ex|exception)\s*\)")


def test_errors_are_told_apart_by_type_not_by_message():
    """No product code sorts an exception by its text: the kinds are types (``params.errors``:
    BadInput, UnknownParameter, Unsupported, Denied, InternalError, and the modules' own)."""
    found = []
    for pkg in sorted(PROJECT):
        for path in sources(pkg):
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if MESSAGE_CLASSIFICATION.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not found, found
    assert MESSAGE_CLASSIFICATION.search('UNSUPPORTED if "not simulated" in str(exc) else DENIED')


def _quick_start():
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```", 2)[1]
    lines = [ln for ln in block.splitlines()[1:] if ln.strip()]
    return lines


def test_pytest_markers_are_strict_and_ruff_runs_in_ci():
    import tomllib
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    opts = cfg["tool"]["pytest"]["ini_options"]
    assert "--strict-markers" in opts["addopts"]
    assert {m.split(":")[0].split("(")[0] for m in opts["markers"]} == {"fast", "e2e", "realtime", "waits", "seconds",
                                                                        "slow", "soak"}
    assert "-m 'not soak'" in opts["addopts"]          # the soak runs are asked for: `pytest -m soak`
    assert "--dist loadgroup" in opts["addopts"]        # the PX4-port tests' group (tests/conftest.py)
    assert "ruff check" in (ROOT / ".ci" / "run").read_text()


def test_readme_quick_start_has_two_commands_and_ci_runs_the_second():
    lines = _quick_start()
    assert len(lines) == 2, lines
    assert "tiltsitl demo" in lines[0]
    assert "pytest" in lines[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert lines[1] in ci, "README's test command must be the one .ci/run runs"


def test_every_module_is_installed():
    """Run against the installed package (CI does), a subpackage left out of the wheel fails here."""
    import importlib

    for pkg in sorted(PROJECT):
        for path in sources(pkg):
            if path.name == "__main__.py":       # importing it would run the process
                continue
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            mod = importlib.import_module(".".join(parts))
            assert mod.__file__ is not None
    assert (Path(importlib.import_module("params").__file__).parent / "airframes" / "tiltarm.toml").is_file()


def test_the_command_lines_share_one_parser_and_one_set_of_argument_types():
    """``tiltsitl`` and ``tiltgcs`` build their parsers on ``params.cli.Parser`` (one-line usage
    errors) and take numbers, ports, files and JSON options from ``params.cli``: no command
    line defines its own number parser or JSON writer."""
    clis = sorted((ROOT / "sim" / "cli").glob("*.py")) + [ROOT / "gcs" / "cli.py"]
    for path in clis:
        text = path.read_text()
        assert "argparse.ArgumentParser(" not in text, f"{path}: use params.cli.Parser"
        assert "json.dump(" not in text, f"{path}: write JSON with params.cli.emit_json"
        assert not re.search(r"def _number\(|def _port\(", text), f"{path}: use params.cli.number / port"


#: where the RK4 integrator may be called: the world (every loop's one step), the hover trim and
#: the numerical linearization (design-time maths on the model); the dynamics module defines it
INTEGRATOR_CALLERS = {"sim/world.py", "sim/trim.py", "sim/inprocess/linearize.py", "sim/dynamics.py"}


def _calls(path: Path, names: set[str]) -> list[int]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            fn = node.func
            name = fn.id if isinstance(fn, ast.Name) else fn.attr if isinstance(fn, ast.Attribute) else None
            if name in names:
                out.append(node.lineno)
    return out


def test_only_the_world_trim_and_linearization_call_the_integrator():
    """One world step under every loop: the SITL's physics process, the campaigns'
    lockstep and the in-process flights all advance the truth through ``sim.world.World``."""
    bad = []
    for pkg in sorted(PROJECT):
        for path in sources(pkg):
            rel = path.relative_to(ROOT).as_posix()
            if rel not in INTEGRATOR_CALLERS:
                bad += [f"{rel}:{line}" for line in _calls(path, {"integrate", "rk4_step", "_integrate"})]
    assert not bad, bad


def test_one_wind_drag_and_one_disturbance_model():
    """The drag of the wind is applied in the world only; the disturbance schedules are the
    world's ``StepDisturbance``; no second wind or disturbance module."""
    bad = []
    for pkg in sorted(PROJECT):
        for path in sources(pkg):
            rel = path.relative_to(ROOT).as_posix()
            if rel not in ("sim/world.py", "sim/wind.py"):
                bad += [f"{rel}:{line}" for line in _calls(path, {"drag_force_ned"})]
    assert not bad, bad
    assert not (ROOT / "sim" / "disturbances.py").exists()
    from sim.inprocess.scenarios import build_scenario
    from sim.world import StepDisturbance

    assert isinstance(build_scenario("disturbance").disturbance, StepDisturbance)


def test_the_modes_traits_are_one_table():
    """On the ground, landing, flying, the landed state and selectable come from
    ``autopilot.modes.TRAITS``, not from copies of ``(Mode.DISARMED, Mode.IDLE)``; the PX4
    mode each shows and DO_SET_MODE's selection by PX4 (main, sub) are the MAVLink layer's
    (``autopilot.mavlink.px4.PX4_MODE_OF``, ``gcs_link.SELECTABLE``), for every mode,
    outcome and severity of the core."""
    from autopilot.mavlink import px4
    from autopilot.mavlink.gcs_link import SELECTABLE
    from autopilot.modes import TRAITS, Mode, Outcome, Severity

    assert set(TRAITS) == set(Mode)
    assert set(px4.PX4_MODE_OF) == {m.value for m in Mode} and set(px4.PX4_MODE_OF.values()) <= set(px4.PX4_MODES)
    assert set(px4.MAV_RESULT_OF) == {o.value for o in Outcome}
    assert set(px4.MAV_SEVERITY_OF) == {s.value for s in Severity}
    assert {k: m.value for k, m in SELECTABLE.items()} == {(4, 3): "hold", (4, 6): "land", (4, 2): "takeoff",
                                                           (4, 4): "trajectory", (6, 0): "offboard", (4, 5): "rtl",
                                                           (3, 0): "posctl", (2, 0): "altctl"}
    assert [m for m in Mode if TRAITS[m].on_ground] == [Mode.DISARMED, Mode.IDLE]
    assert [m for m in Mode if TRAITS[m].landing] == [Mode.LAND, Mode.FAILSAFE]
    assert TRAITS[Mode.TAKEOFF].landed_state == "takeoff" and TRAITS[Mode.HOLD].flying
    assert px4.mode_name(px4.custom_mode_of(Mode.FAILSAFE)) == "AUTO.LAND"
    copies = []
    for pkg in ("autopilot", "sim", "gcs"):
        for path in sources(pkg):
            text = path.read_text()
            for pattern in ("(Mode.DISARMED, Mode.IDLE", "(Mode.IDLE, Mode.LAND", "(Mode.LAND, Mode.FAILSAFE"):
                if pattern in text:
                    copies.append(f"{path.relative_to(ROOT)}: {pattern}")
    assert not copies, copies


def test_the_ulog_codec_exists_once_and_only_it_reads_pyulog():
    """ULog is written and read in ``params/ulog.py`` alone (the flight log, the physics, the
    ground station's replay use it): no second writer of the magic, no other pyulog import."""
    for pkg in sorted(PROJECT) + ["bench"]:
        for path in sources(pkg):
            rel = path.relative_to(ROOT).as_posix()
            if rel == "params/ulog.py":
                continue
            assert not {n for n in imports_of(path) if n.split(".")[0] == "pyulog"}, f"{rel} imports pyulog"
            text = path.read_text()
            assert "\\x55\\x4c\\x6f\\x67" not in text.lower() and "b\"ulog\\x01" not in text.lower(), rel
