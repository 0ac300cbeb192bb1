"""Module boundaries (brief: layout rules) checked on the source, plus README/CI consistency."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = {"autopilot", "sim", "gcs", "params"}
#: physics modules: may use only the pure rotation maths of the flight stack
PHYSICS = {"sim/dynamics.py", "sim/model.py"}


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


def test_physics_uses_only_rotation_maths_from_the_flight_stack():
    for rel in PHYSICS:
        names = imports_of(ROOT / rel)
        flight = {n for n in names if n.split(".")[0] == "autopilot"}
        assert flight <= {"autopilot.rotation"}, f"{rel} imports {flight}"


def test_no_global_rng_or_wall_clock_in_logic():
    pattern = re.compile(r"np\.random\.(rand|randn|random|seed|uniform|normal)\(|time\.time\(|datetime\.now")
    for pkg in ("autopilot", "sim", "params"):
        for path in sources(pkg):
            text = path.read_text()
            assert not pattern.search(text), f"{path.relative_to(ROOT)}: global RNG or wall clock"


def _quick_start():
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```", 2)[1]
    lines = [ln for ln in block.splitlines()[1:] if ln.strip()]
    return lines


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
