"""Typed errors (``params.errors``): the kind of failure is a type. The user's bad input exits 2
with one line and leaves no file; a bug (injected here into a command's implementation) exits
70 with a short report and the path of its saved traceback, in process (``tiltsitl``,
``tiltgcs``) and as a process (``python -m sim``, ``python -m autopilot``); the estimator's
refusals are counted, its bugs go through."""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from params.errors import (EX_SOFTWARE, BadInput, Denied, InternalError, TiltsitlError, UnknownParameter, Unsupported,
                           command_failed, save_traceback)

ROOT = Path(__file__).resolve().parents[1]
#: a numpy-style ValueError: a bug's, never the user's
NUMPY_ERROR = "operands could not be broadcast together with shapes (3,) (4,)"


def _domain_errors():
    from autopilot.allocation import AllocationError
    from autopilot.control.registry import LawError
    from autopilot.estimator import RejectedSample
    from autopilot.mavlink.hil import HilError
    from autopilot.plugins import PluginError
    from gcs.cli import InputError
    from gcs.link import VehicleError
    from params.airframe import AirframeError
    from params.campaign import CampaignSpecError
    from params.cli import OutputPathError
    from params.faults import FaultError, UnsupportedFault
    from params.flightfile import FlightFileError
    from params.noise import NoiseTableError
    from params.parameters import ParameterError, UnknownParameterName
    from params.signing import KeyFileError
    from sim.campaign.engines import EngineError
    from sim.campaign.results import CampaignDirError
    from sim.inprocess.analysis import NotATandemError
    from sim.inprocess.flightlog import FlightLogError
    from sim.trim import TrimError

    bad_input = [AirframeError, ParameterError, FaultError, CampaignSpecError, KeyFileError, NoiseTableError,
                 FlightFileError, OutputPathError, PluginError, HilError, LawError, AllocationError, EngineError,
                 CampaignDirError, FlightLogError, NotATandemError, TrimError, InputError]
    return ([(e, BadInput) for e in bad_input] + [(UnknownParameterName, UnknownParameter),
                                                  (UnknownParameterName, ParameterError),
                                                  (UnsupportedFault, Unsupported), (UnsupportedFault, FaultError),
                                                  (VehicleError, TiltsitlError), (RejectedSample, TiltsitlError)])


def test_the_hierarchy():
    assert issubclass(BadInput, ValueError) and issubclass(BadInput, TiltsitlError)
    assert issubclass(UnknownParameter, BadInput)
    for kind in (Unsupported, Denied, InternalError):
        assert issubclass(kind, TiltsitlError) and not issubclass(kind, ValueError)
    for cls, base in _domain_errors():
        assert issubclass(cls, base), (cls, base)
    from autopilot.estimator import RejectedSample

    assert not issubclass(RejectedSample, BadInput)       # escaping the core, it would be a bug (70)
    import gcs.client
    import gcs.link

    assert gcs.link.BadInput is BadInput and gcs.client.BadInput is BadInput


def test_command_failed_sorts_by_kind(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    for exc in (BadInput("no such thing"), Unsupported("not simulated"), Denied("not now")):
        assert command_failed("prog", exc) == 2
        assert capsys.readouterr().err == f"prog: error: {exc}\n"
    assert command_failed("prog", FileNotFoundError(2, "No such file or directory", "x.npz")) == 1
    assert capsys.readouterr().err == "prog: error: x.npz: No such file or directory\n"
    assert not list(tmp_path.iterdir())                   # the user's errors leave no file
    try:
        raise InternalError("the two logs do not share their sample times")
    except InternalError as exc:
        assert command_failed("prog", exc) == EX_SOFTWARE
    _assert_report(capsys.readouterr().err, "prog", "InternalError", "the two logs do not share", tmp_path,
                   "test_command_failed_sorts_by_kind")


def test_save_traceback_numbers_its_files(tmp_path):
    try:
        1 / 0
    except ZeroDivisionError as exc:
        a, b = save_traceback("python -m sim", exc, tmp_path), save_traceback("python -m sim", exc, tmp_path)
    assert a != b and a.parent == b.parent == tmp_path
    assert a.name.startswith("sim-crash-") and a.suffix == ".txt"
    assert "ZeroDivisionError" in a.read_text() and not list(tmp_path.glob(".*.tmp"))


def _assert_report(err: str, prog: str, kind: str, message: str, folder: Path, function: str) -> Path:
    """The two-line report of a bug, and its traceback file in ``folder`` naming ``function``."""
    lines = err.splitlines()
    assert len(lines) == 2, err
    assert lines[0].startswith(f"{prog}: internal error: {kind}: ") and message in lines[0], err
    assert "Traceback" not in err and "please report it" in lines[1], err
    crashes = sorted(folder.glob(f"{prog}-crash-*.txt"))
    assert len(crashes) == 1 and str(crashes[0]) in lines[1], (err, crashes)
    text = crashes[0].read_text()
    assert "Traceback (most recent call last)" in text and function in text and kind in text, text
    return crashes[0]


# -- in process: tiltsitl and tiltgcs ------------------------------------------------------------

def injected_zero_division(*args, **kwargs):
    return 1 / 0


def injected_numpy_error(*args, **kwargs):
    raise ValueError(NUMPY_ERROR)


@pytest.fixture()
def crash_dir(tmp_path, monkeypatch):
    """The temporary directory, where the traceback files go, is the test's own."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


@pytest.mark.parametrize("bug, kind, message", [(injected_zero_division, "ZeroDivisionError", "division by zero"),
                                                (injected_numpy_error, "ValueError", NUMPY_ERROR)])
def test_a_bug_in_tiltsitl_airframe_show_exits_70_with_a_report(bug, kind, message, crash_dir, monkeypatch, capsys):
    import sim.cli.airframe
    from sim.cli.main import main

    monkeypatch.setattr(sim.cli.airframe, "airframe_report", bug)
    assert main(["airframe", "show", "tiltarm"]) == EX_SOFTWARE
    out, err = capsys.readouterr()
    assert out == ""
    _assert_report(err, "tiltsitl", kind, message, crash_dir, bug.__name__)


def test_a_bug_in_tiltsitl_controller_list_exits_70(crash_dir, monkeypatch, capsys):
    from autopilot.control.registry import Capabilities
    from sim.cli.main import main

    monkeypatch.setattr(Capabilities, "as_dict", injected_numpy_error)      # only the listing calls it
    assert main(["controller", "list"]) == EX_SOFTWARE
    _assert_report(capsys.readouterr().err, "tiltsitl", "ValueError", NUMPY_ERROR, crash_dir, "injected_numpy_error")


def test_a_bug_in_an_argument_check_exits_70_not_as_a_usage_error(crash_dir, monkeypatch, capsys):
    import params.airframe
    from sim.cli.main import main

    monkeypatch.setattr(params.airframe, "load_airframe", injected_zero_division)   # the --airframe type's
    assert main(["design", "loopshaping", "--airframe", "tandem"]) == EX_SOFTWARE
    _assert_report(capsys.readouterr().err, "tiltsitl", "ZeroDivisionError", "division by zero", crash_dir,
                   "injected_zero_division")


def test_tiltsitl_bad_input_still_exits_2_and_writes_no_file(crash_dir, capsys):
    from sim.cli.main import main

    assert main(["airframe", "show", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tiltsitl: error: ") and "unknown airframe 'nope'" in err
    assert not list(crash_dir.iterdir())


def test_a_bug_in_tiltgcs_key_new_exits_70_with_a_report(crash_dir, tmp_path, monkeypatch, capsys):
    import params.signing
    from gcs.cli import main

    monkeypatch.setattr(params.signing, "new_key", injected_zero_division)
    assert main(["key", "new", str(tmp_path / "k.key")]) == EX_SOFTWARE
    _assert_report(capsys.readouterr().err, "tiltgcs", "ZeroDivisionError", "division by zero", crash_dir,
                   "injected_zero_division")
    assert not (tmp_path / "k.key").exists()


def test_a_bug_in_a_tiltgcs_vehicle_command_exits_70(crash_dir, monkeypatch, capsys):
    import gcs.client
    from gcs.cli import main

    monkeypatch.setattr(gcs.client.Vehicle, "connect", classmethod(injected_numpy_error))
    assert main(["status", "--url", "udpin:127.0.0.1:1", "--timeout", "0.1"]) == EX_SOFTWARE
    _assert_report(capsys.readouterr().err, "tiltgcs", "ValueError", NUMPY_ERROR, crash_dir, "injected_numpy_error")


def test_tiltgcs_bad_input_still_exits_2_and_writes_no_file(crash_dir, tmp_path, capsys):
    from gcs.cli import main

    mission = tmp_path / "m.csv"
    mission.write_text("1,2,nan\n")
    assert main(["mission", "upload", str(mission), "--url", "udpin:127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tiltgcs: error: ") and "must be finite" in err
    assert not list(crash_dir.iterdir())


# -- as processes: python -m sim, python -m autopilot -------------------------------------------

def _run(args: list[str], tmp: Path) -> subprocess.CompletedProcess:
    import os

    env = {**os.environ, "TMPDIR": str(tmp)}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)


@pytest.mark.parametrize("module, argv, expect", [
    ("sim", ["--duration", "0"], "sim: error: --duration must be positive, got 0.0"),
    ("autopilot", ["--sysid", "0"], "autopilot: error: --sysid must be in [1, 254], got 0"),
])
def test_a_process_given_bad_input_exits_2_with_one_line(module, argv, expect, tmp_path):
    done = _run(["-m", module, *argv], tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr == expect + "\n" and done.stdout == ""
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("prog, patch", [
    ("sim", "import sim.process as m; m.configs = injected_bug"),
    ("autopilot", "import autopilot.app as m; m.FlightCore = injected_bug"),
])
def test_a_bug_in_a_process_exits_70_with_a_report(prog, patch, tmp_path):
    code = (f"import sys\ndef injected_bug(*a, **k):\n    return 1 / 0\n{patch}\n"
            "sys.argv[0] = 'injected'\nsys.exit(m.main([]))\n")
    done = _run(["-c", code], tmp_path)
    assert done.returncode == EX_SOFTWARE, done.stderr
    _assert_report(done.stderr, prog, "ZeroDivisionError", "division by zero", tmp_path, "injected_bug")


# -- the estimator's refusals and its bugs ------------------------------------------------------

@pytest.fixture(scope="module")
def core_factory():
    from autopilot.core import FlightCore
    from params import load_airframe

    af = load_airframe("tiltarm")
    return lambda: FlightCore(af, "geometric")


def _sample(core, t_us: int, accel=(0.0, 0.0, -9.81)):
    return core.step_arrays(t_us, np.array(accel, dtype=float), np.zeros(3), np.array([0.2, 0.0, 0.4]), 0.0,
                            np.zeros(3), np.zeros(3))


def test_a_refused_sample_is_counted_and_a_bug_in_the_update_goes_through(core_factory, monkeypatch):
    from autopilot.estimator import RejectedSample

    core = core_factory()
    _sample(core, 4000, accel=(np.nan, 0.0, -9.81))            # non-finite: refused by design
    assert core.rejected_samples == 1
    _sample(core, 8000)
    _sample(core, 8000 - 4000)                                 # older than the last: refused
    assert core.rejected_samples == 2
    with pytest.raises(RejectedSample):
        core.estimator.update_arrays(0.0, np.array([np.inf, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    for bug, kind in ((injected_zero_division, ZeroDivisionError), (injected_numpy_error, ValueError)):
        monkeypatch.setattr(core.estimator, "_update_uninitialized", bug)
        with pytest.raises(kind) as raised:
            _sample(core, 12000)
        assert not isinstance(raised.value, RejectedSample)
        assert core.rejected_samples == 2                      # a bug is not a refused sample


def test_a_bug_after_initialization_goes_through(core_factory, monkeypatch):
    import autopilot.estimator

    core = core_factory()
    t = 0
    while not core.estimator.initialized:
        t += 4000
        _sample(core, t)
    monkeypatch.setattr(autopilot.estimator, "_step", injected_numpy_error)
    with pytest.raises(ValueError, match="broadcast"):
        _sample(core, t + 4000)
    assert core.rejected_samples == 0
