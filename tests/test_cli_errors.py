"""Every command of both command lines, given what a user gets wrong (an unwritable output path,
an out-of-range number, a malformed URL, an unknown name), exits 2 with one line on stderr, no
traceback, nothing on stdout, and before any of its work starts: the functions that fly, analyse,
link or record are replaced by tripwires here, so a check that came after the work would fail.

The sweep is complete by construction: ``test_every_command_is_swept`` walks both parsers and
fails for a command without a case here."""

from __future__ import annotations

import argparse

import pytest

from gcs.cli import build_parser as gcs_parser
from gcs.cli import main as gcs_main
from sim.cli.main import build_parser as sitl_parser
from sim.cli.main import main as sitl_main

NOWHERE = "/nonexistent-dir-of-tiltsitl"

#: (command words, extra arguments, what the one line must say)
SITL_CASES = [
    (["airframe", "show"], ["nope"], "unknown airframe 'nope'"),
    (["airframe", "show"], ["tiltarm", "--json-out", f"{NOWHERE}/a.json"], f"directory {NOWHERE} does not exist"),
    (["airframe", "list"], ["--bogus"], "unrecognized arguments: --bogus"),
    (["demo"], ["-o", f"{NOWHERE}/x.rrd"], f"directory {NOWHERE} does not exist"),
    (["demo"], ["-o", "flight.png"], "must end in .rrd"),
    (["demo"], ["--speed", "0"], "argument --speed: must be in [0.1, 50], got 0"),
    (["demo"], ["--seed", "-1"], "argument --seed: must be in [0"),
    (["demo"], ["--json-out", f"{NOWHERE}/d.json"], f"directory {NOWHERE} does not exist"),
    (["demo"], ["--airframe", "tandem"], "the SITL demo flies the tilt-arm"),
    (["demo"], ["--airframe", "nope"], "unknown airframe 'nope'"),
    (["demo"], ["--log", "f.npz"], "--log is the in-process demo's flight log"),
    (["fly"], ["loop"], "unknown scenario 'loop'"),
    (["fly"], ["eight", "--controller", "pid"], "unknown controller 'pid'"),
    (["fly"], ["eight", "--controller", f"{NOWHERE}/law.py:Law"], f"no file {NOWHERE}/law.py"),
    (["fly"], ["eight", "--controller", "no_such_pkg.mod:Law"], "no module 'no_such_pkg.mod'"),
    (["fly"], ["eight", "--controller", "autopilot.control.geometric:Nope"], "no class Nope in"),
    (["fly"], ["eight", "--param", "GEO_KP=9999"], "GEO_KP: 9999 out of range [0, 500]"),
    (["fly"], ["eight", "--param", "FL_P_ROOT1=-1"], "--param FL_P_ROOT1: not an allocation parameter nor one of "
                                                      "law 'geometric'"),
    (["controller", "new"], ["Bad Name"], "law name 'Bad Name': 1-32 characters"),
    (["controller", "new"], ["mylaw", "--dir", NOWHERE], f"--dir {NOWHERE}: no such directory"),
    (["controller", "check"], ["pid"], "unknown controller 'pid'"),
    (["controller", "check"], ["geometric", "--airframe", "nope"], "unknown airframe 'nope'"),
    (["controller", "list"], ["--bogus"], "unrecognized arguments: --bogus"),
    (["fly"], ["eight", "--airframe", "nope"], "unknown airframe 'nope'"),
    (["fly"], ["eight", "--plot", f"{NOWHERE}/e.png"], f"directory {NOWHERE} does not exist"),
    (["fly"], ["eight", "--json-out", f"{NOWHERE}/e.json"], f"directory {NOWHERE} does not exist"),
    (["fly"], ["eight", "--seed", "x"], "argument --seed: not a whole number: 'x'"),
    (["fly"], ["eight", "--seed", "3"], "--seed seeds the --noise generator: give --noise thesis too"),
    (["demo"], ["--in-process", "--speed", "3"], "--speed: the SITL demo's"),
    (["run"], ["--metrics-from", "5"], "--metrics' options: give --metrics too"),
    (["analyze", "mu"], ["--mass"], "--mass: tilt-arm only"),
    (["analyze", "sensitivity"], ["--airframe", "tiltarm", "--exact"], "--exact: tandem only"),
    (["run"], ["--speed", "0"], "argument --speed: must be in [0.1, 50], got 0"),
    (["run"], ["--duration", "-1"], "argument --duration: must be in (0"),
    (["run"], ["--hil-port", "70000"], "argument --hil-port: must be in [1, 65535], got 70000"),
    (["run"], ["--controller", "pid"], "unknown controller 'pid'"),
    (["run"], ["--scenario", "loop"], "unknown scenario 'loop'"),
    (["run"], ["--airframe", "nope"], "unknown airframe 'nope'"),
    (["run"], ["--sensor-rate", "-5"], "argument --sensor-rate: must be in [1, 10000], got -5"),
    (["run"], ["--sensor-rate", "100", "--rate", "30"], "must be a whole multiple of the control rate 30 Hz"),
    (["run"], ["--gcs", "tcp:127.0.0.1:5760"], "expected udpout:HOST:PORT"),
    (["run"], ["--gcs-fault", "drop=2"], "link fault drop must be a probability in [0, 1], got 2.0"),
    (["run"], ["--api-fault", "lossy99"], "not a preset (lossy10, lossy30, lte, satcom) nor key=value pairs"),
    (["run"], ["--hil-fault", "delay=20ms"], "--hil-fault: no delay on the lockstep HIL link"),
    (["run"], ["--scenario", "hover", "--gcs-fault", "lossy10"], "--gcs-fault: this run has no GCS link"),
    (["run"], ["--signing-key", f"{NOWHERE}/k.key"], "no such file"),
    (["run"], ["--api", "udpout:127.0.0.1:99999"], "port out of range"),
    (["run"], ["--log", f"{NOWHERE}/s.npz"], f"directory {NOWHERE} does not exist"),
    (["run"], ["--autopilot-log", "ap.txt"], "must end in .npz"),
    (["run"], ["--home", "95,8.5,488"], "argument --home: home latitude must be in [-85, 85], got 95.0"),
    (["run"], ["--home", "47.3,8.5"], "needs LAT,LON,ALT or LAT,LON,ALT,YAW"),
    (["run"], ["-i", "300"], "instance 300 is beyond the MAVLink space: system id N+1 must be <= 254"),
    (["run"], ["--wind", "nan,0,0"], "argument --wind: wind N must be finite and within +-50, got nan"),
    (["run"], ["--wind", "3,0"], "needs three values N,E,D"),
    (["run"], ["--gusts", "-1"], "argument --gusts: must be in [0, 20], got -1"),
    (["run"], ["--battery-capacity", "0"], "argument --battery-capacity: must be in (0, 1000], got 0"),
    (["run"], ["--battery-capacity", "-2"], "argument --battery-capacity: must be in (0, 1000], got -2"),
    (["run"], ["--no-gcs", "--gcs", "udpout:127.0.0.1:14550"], "--no-gcs and --gcs contradict each other"),
    (["run"], ["--count", "2", "--hil-port", "4600"], "--hil-port cannot be given with it"),
    (["run"], ["--count", "0"], "argument --count: must be in [1, 16], got 0"),
    (["run"], ["--gnss-rate", "7"], "the GNSS rate 7 Hz must divide the sensor rate 250 Hz"),
    (["logs"], ["--log-dir", f"{NOWHERE}"], f"no run folders: {NOWHERE} does not exist"),
    (["linkfault"], ["--listen", "24550", "--to", "127.0.0.1:14550", "--fault", "lossy99"],
     "argument --fault: link fault 'lossy99': not a preset"),
    (["linkfault"], ["--listen", "24550", "--to", "14550"], "argument --to: expected HOST:PORT"),
    (["linkfault"], ["--listen", "24550", "--to", "127.0.0.1:14550", "--up", "drop=2"],
     "argument --up: link fault drop must be a probability in [0, 1], got 2.0"),
    (["design"], ["loopshaping", "--airframe", "nope"], "unknown airframe 'nope'"),
    (["design"], ["pid"], "invalid choice: 'pid'"),
    (["analyze", "linearize"], ["--json-out", f"{NOWHERE}/l.json"], f"directory {NOWHERE} does not exist"),
    (["analyze", "margins"], ["--airframe", "nope"], "unknown airframe 'nope'"),
    (["analyze", "uncertain-model"], ["--samples", "0"], "argument --samples: must be in [1, 100000], got 0"),
    (["analyze", "mu"], ["--points", "0"], "argument --points: must be in [1, 100000], got 0"),
    (["analyze", "mu"], ["--plot", f"{NOWHERE}/mu.png"], f"directory {NOWHERE} does not exist"),
    (["analyze", "mu"], ["--sigma", "1.5"], "sigma must be in (0, 1), got 1.5"),
    (["analyze", "mu"], ["--w-min", "10", "--w-max", "1"], "--w-min 10 must be below --w-max 1"),
    (["analyze", "sensitivity"], ["--eps", "-1"], "argument --eps: must be positive, got -1"),
    (["analyze", "skewed"], ["--models", "foo"], "unknown model set 'foo' (one of: paper)"),
    (["analyze", "skewed"], ["--jobs", "0"], "argument --jobs: must be in [1, 256], got 0"),
    (["analyze", "trim"], ["--speed", "0:12:-1"], "'0:12:-1': STEP must be positive and STOP at least START"),
    (["analyze", "trim"], ["--speed", "fast"], "not a speed or START:STOP:STEP: 'fast'"),
    (["analyze", "trim"], ["--attitude", "banked"], "unknown attitude policy 'banked' (one of: pitch, level)"),
    (["analyze", "trim"], ["--plot", f"{NOWHERE}/t.png"], f"directory {NOWHERE} does not exist"),
    (["analyze", "power"], ["--compare", "hexa"], "unknown airframe 'hexa'"),
    (["analyze", "envelope"], ["--airframe", "tiltarm"], "the paper's uncertain model is for the tandem layout"),
    (["analyze", "envelope"], ["--mixing", "magic"], "unknown mixing 'magic' (one of: paper, allocation)"),
    (["analyze", "envelope"], ["--actuators", "fast"], "unknown actuators 'fast' (one of: ideal, modelled, both)"),
    (["analyze", "envelope"], ["--points", "2"], "argument --points: must be in [4, 200], got 2"),
    (["analyze", "power"], ["--drag", "0.1,0.1"], "argument --drag: drag: needs three values X,Y,Z, got '0.1,0.1'"),
    (["bench", "sitl"], ["--seconds", "0"], "argument --seconds: must be in (0"),
    (["bench", "sitl"], ["--json-out", f"{NOWHERE}/b.json"], f"directory {NOWHERE} does not exist"),
    (["results"], ["-o", f"{NOWHERE}/r.md"], f"directory {NOWHERE} does not exist"),
    (["campaign", "list"], ["--json-out", f"{NOWHERE}/c.json"], f"directory {NOWHERE} does not exist"),
    (["campaign", "run"], ["nope"], "nope"),
    (["campaign", "run"], ["inertia", "--workers", "0"], "--workers must be at least 1, got 0"),
    (["campaign", "run"], ["inertia", "--delay", "x"], "comma-separated list of integers"),
    (["campaign", "run"], ["inertia", "--engine", "cloud"], "invalid choice: 'cloud'"),
    (["campaign", "replay"], [NOWHERE, "abc"], NOWHERE),
    (["campaign", "replay"], [".", "abc", "--plot", f"{NOWHERE}/p.png"], f"directory {NOWHERE} does not exist"),
    (["campaign", "replay"], [".", "abc", "--rrd", "x.png"], "must end in .rrd"),
    (["campaign", "resume"], [NOWHERE], f"{NOWHERE}: not a campaign directory (no campaign.json)"),
    (["campaign", "resume"], [".", "--workers", "0"], "not a campaign directory"),
    # destinations the mode bits call writable (root) where nothing can be created: tried, not guessed
    (["fly"], ["eight", "--plot", "/proc/tiltsitl.png"], "file /proc/tiltsitl.png: cannot write in /proc ("),
    (["demo"], ["-o", "/proc/tiltsitl.rrd"], "file /proc/tiltsitl.rrd: cannot write in /proc ("),
    (["results"], ["-o", "/proc/tiltsitl.md"], "file /proc/tiltsitl.md: cannot write in /proc ("),
    (["campaign", "run"], ["noise", "--out", "/proc/tiltsitl"], "--out /proc/tiltsitl: cannot write under /proc ("),
    (["run"], ["--scenario", "hover", "--log-dir", "/proc/tiltsitl"],
     "--log-dir /proc/tiltsitl: cannot write under /proc ("),
]

URL = "udpin:127.0.0.1:1"          # never reached: the argument errors come first
GCS_CASES = [
    (["key", "new"], [f"{NOWHERE}/k.key"], f"directory {NOWHERE} does not exist"),
    (["mission", "start"], ["--max-time", "5"], "--max-time bounds the wait: give --wait too"),
    (["status"], ["--signing-key", f"{NOWHERE}/k.key"], "no such file"),
    (["replay"], [f"{NOWHERE}/log.npz"], "no such file"),
    (["replay"], ["log.npz", "-o", f"{NOWHERE}/a.rrd"], f"directory {NOWHERE} does not exist"),
    (["status"], ["--url", "udpin:0.0.0.0:99999"], "port out of range"),
    (["status"], ["--url", "serial:/dev/ttyUSB0"], "expected udpin:HOST:PORT or udpout:HOST:PORT or tcp:HOST:PORT"),
    (["status"], ["--timeout", "0"], "argument --timeout: must be in [0.01, 3600], got 0"),
    (["status"], ["--json-out", f"{NOWHERE}/s.json"], f"directory {NOWHERE} does not exist"),
    (["arm"], ["--url", "udpin:host"], "expected udpin:HOST:PORT"),
    (["disarm"], ["--timeout", "-3"], "argument --timeout: must be in [0.01, 3600], got -3"),
    (["takeoff"], ["-1"], "argument ALT: must be in [0, 1000], got -1"),
    (["land"], ["--max-time", "0"], "argument --max-time: must be in [0.1, 100000], got 0"),
    (["takeoff"], ["--no-wait", "--max-time", "5"], "no meaning with --no-wait"),
    (["view"], ["--verbose"], "with FILE.rrd only"),
    (["mode"], ["acro"], "invalid choice: 'acro'"),
    (["goto"], ["0", "0", "nan"], "argument D: must be finite, got 'nan'"),
    (["goto"], ["0", "0", "-2", "--roll", "100"], "argument --roll: must be in [-90, 90], got 100"),
    (["fly"], ["loop"], "unknown reference"),
    (["fly"], [f"{NOWHERE}/f.csv"], "cannot read flight file"),
    (["fly"], ["eight", "--speed", "5"], "argument --speed: must be in [0.05, 2], got 5"),
    (["mission", "upload"], [f"{NOWHERE}/m.csv"], "cannot read mission"),
    (["mission", "upload"], [f"{NOWHERE}/m.plan"], "cannot read"),
    (["sticks"], [f"{NOWHERE}/s.csv"], "cannot read stick script"),
    (["sticks"], ["s.csv", "--mode", "manual"], "invalid choice: 'manual'"),
    (["mission", "download"], [f"{NOWHERE}/m.csv"], f"directory {NOWHERE} does not exist"),
    (["mission", "clear"], ["--url", "udp:1.2.3.4:5"], "expected udpin:HOST:PORT"),
    (["mission", "start"], ["--url", "udpin:1.2.3.4:x"], "port must be a number"),
    (["param", "list"], ["--url", "udpout:1.2.3.4:0"], "port out of range"),
    (["param", "get"], [], "the following arguments are required: NAME"),
    (["param", "set"], ["GEO_KP", "nan"], "argument VALUE: must be finite, got 'nan'"),
    (["param", "save"], ["--timeout", "1e9"], "argument --timeout: must be in [0.01, 3600]"),
    (["param", "load"], [f"{NOWHERE}/p.params"], "cannot read parameters"),
    (["watch"], ["--duration", "-1"], "argument --duration: must be in [0, 1e+06], got -1"),
    (["record"], [f"{NOWHERE}/x.rrd"], f"directory {NOWHERE} does not exist"),
    (["record"], ["x.txt"], "must end in .rrd"),
    (["record"], ["x.rrd", "--airframe", "nope"], "unknown airframe 'nope'"),
    (["view"], ["--web-port", "0"], "argument --web-port: must be in [1, 65535], got 0"),
    (["view"], [f"{NOWHERE}/x.rrd"], "no such file"),
    (["demo"], ["-o", f"{NOWHERE}/x.rrd"], f"directory {NOWHERE} does not exist"),
    (["demo"], ["--json-out", f"{NOWHERE}/d.json"], f"directory {NOWHERE} does not exist"),
]


def _leaves(parser: argparse.ArgumentParser, prefix=()) -> list[tuple[str, ...]]:
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [tuple(prefix)]
    return [leaf for name, p in subs[0].choices.items() for leaf in _leaves(p, (*prefix, name))]


def test_every_command_is_swept():
    for parser, cases in ((sitl_parser(), SITL_CASES), (gcs_parser(), GCS_CASES)):
        swept = {tuple(words) for words, _, _ in cases}
        missing = [" ".join(leaf) for leaf in _leaves(parser) if leaf not in swept]
        assert not missing, f"{parser.prog}: no bad-input case for {missing}"


@pytest.fixture()
def tripwires(monkeypatch):
    """The work of every command replaced by a function that fails the test if it is reached."""
    import gcs.client
    import gcs.replay
    import sim.campaign.runner
    import sim.cli.launcher
    import sim.cli.sitl_bench
    import sim.inprocess.analysis
    import sim.inprocess.demo
    import sim.inprocess.fly
    import sim.inprocess.linearize
    import sim.inprocess.results

    def tripwire(*a, **k):
        raise AssertionError("the command started its work before checking its arguments")
    for mod, name in ((sim.inprocess.fly, "fly_scenario"), (sim.cli.launcher, "launch"),
                      (sim.inprocess.results, "build_results"), (sim.inprocess.analysis, "uncertain_loop"),
                      (sim.inprocess.analysis, "skewed_analysis"), (sim.inprocess.analysis, "uncertain_model_check"),
                      (sim.inprocess.linearize, "compare_hover_models"), (sim.campaign.runner, "run_campaign"),
                      (sim.inprocess.demo, "in_process_demo"), (sim.cli.sitl_bench, "bench_sitl"),
                      (gcs.replay, "flight_to_rrd")):
        monkeypatch.setattr(mod, name, tripwire)
    monkeypatch.setattr(gcs.client.Vehicle, "connect", classmethod(tripwire))


def _one_line_exit_2(main, argv, expect, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as exc:                   # argparse's own exit (tiltsitl keeps its convention)
        rc = exc.code
    out, err = capsys.readouterr()
    assert rc == 2, (argv, rc, err)
    assert out == "", (argv, out)
    assert err.count("\n") == 1 and err.endswith("\n"), (argv, err)
    assert "Traceback" not in err
    assert expect in err, (argv, err)


@pytest.mark.parametrize("words, extra, expect", SITL_CASES, ids=[" ".join(c[0] + c[1]) for c in SITL_CASES])
def test_tiltsitl_bad_input(words, extra, expect, tripwires, capsys, tmp_path, monkeypatch):
    _one_line_exit_2(sitl_main, words + extra, expect, capsys, tmp_path, monkeypatch)


@pytest.mark.parametrize("words, extra, expect", GCS_CASES, ids=[" ".join(c[0] + c[1]) for c in GCS_CASES])
def test_tiltgcs_bad_input(words, extra, expect, tripwires, capsys, tmp_path, monkeypatch):
    argv = words + extra if any(a in ("--url", "replay") for a in words + extra) else words + extra + ["--url", URL]
    _one_line_exit_2(gcs_main, argv, expect, capsys, tmp_path, monkeypatch)


def test_the_deprecated_json_file_still_writes_and_warns(tmp_path, capsys, monkeypatch):
    """``--json FILE`` (the old spelling) writes FILE and says, on one line, what to use."""
    import json

    out = tmp_path / "af.json"
    assert sitl_main(["analyze", "margins", "--json", str(out)]) == 0
    err = capsys.readouterr().err
    assert "--json FILE is deprecated" in err and "--json-out FILE" in err
    assert json.loads(out.read_text())["channels"]


def test_docs_cli_md_is_the_parsers_reference():
    """docs/cli.md lists every command with its options: generated from the parsers, kept current."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("cli_reference", root / "docs" / "cli_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (root / "docs" / "cli.md").read_text(encoding="utf-8") == mod.reference(), \
        "docs/cli.md is stale: python docs/cli_reference.py > docs/cli.md"


def test_a_ctrl_c_inside_a_c_callback_is_delivered_and_sigterm_closes(tmp_path):
    """``params.cli.handle_stop_signals``: a KeyboardInterrupt raised where Python can only drop
    it (a ctypes callback, as numba's compiler calls; the default prints a traceback and loses
    the Ctrl-C) reaches the main thread; SIGTERM becomes ``Terminated``."""
    import subprocess
    import sys

    script = tmp_path / "stop.py"
    script.write_text('''
import ctypes, os, signal, time
from params.cli import Terminated, handle_stop_signals
signal.signal(signal.SIGINT, signal.default_int_handler)  # as a terminal's process has it (a background
handle_stop_signals()                                     # job's parent may have SIGINT ignored)
def cb():
    raise KeyboardInterrupt
callback = ctypes.CFUNCTYPE(None)(cb)
try:
    callback()                                   # swallowed by ctypes: "Exception ignored ..."
    guard = time.monotonic() + 10.0
    while time.monotonic() < guard:
        time.sleep(0.01)
    print("lost")
except KeyboardInterrupt:
    print("delivered")
try:
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(10.0)
    print("not terminated")
except Terminated:
    print("terminated")
''')
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert done.stdout.split() == ["delivered", "terminated"], done.stdout + done.stderr
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr, done.stderr


def test_a_stop_during_a_recordings_close_waits_for_its_rename(tmp_path):
    """``gcs.rrdfile.saved`` closes a recording and renames it onto the user's file inside
    ``params.cli.stop_signals_held``: a SIGTERM that lands between the flush and the rename
    (the launcher's, while the ground station closes after a Ctrl-C) is delivered after the
    rename, so the new file replaces the old one, and then stops the process (Terminated)."""
    import subprocess
    import sys

    script = tmp_path / "close.py"
    script.write_text('''
import os, signal, sys, time
from params.cli import Terminated, handle_stop_signals
from gcs.rrdfile import part_path, saved
handle_stop_signals()
path = sys.argv[1]
class Rec:                                      # a recording stream whose flush is slow
    def save(self, p):
        open(p, "wb").write(b"new")
    def flush(self):
        os.kill(os.getpid(), signal.SIGTERM)
        t = time.monotonic() + 0.3
        while time.monotonic() < t:
            pass
        print("flushed")
    def disconnect(self):
        print("closed")
try:
    with saved(Rec(), path):
        pass
    print("not terminated")
except Terminated:
    print("terminated", open(path, "rb").read().decode(), os.path.exists(part_path(path)))
''')
    target = tmp_path / "flight.rrd"
    target.write_bytes(b"old")
    done = subprocess.run([sys.executable, str(script), str(target)], capture_output=True, text=True, timeout=60)
    assert done.stdout.split() == ["flushed", "closed", "terminated", "new", "False"], done.stdout + done.stderr
