"""Campaign engines as real processes: ``local`` with two workers and ``dask`` against a
real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1 write the same lines as
``serial``; a worker killed mid-campaign loses and duplicates nothing; Ctrl-C leaves a valid
``results.jsonl`` that ``--resume`` completes; ``replay`` reproduces a line exactly.

The tests wait on the results file (flights done), never on fixed sleeps."""

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sim.cli.main import main as tiltsitl
from sitl_helpers import processes

pytestmark = [pytest.mark.e2e]

WALL = ("wall_s", "wall_time_s")
SPEC = """name = "tiny"
description = "two laws and a user's, random masses and noise, a short tilted hover"
scenario = "hover-attitude"
laws = ["fl", "geometric", "{law}"]
feedback = "truth+noise"
duration_s = {duration}
seed = 12
samples = {n}

[[dimensions]]
kind = "uniform"
parameter = "mass_scale"
low = 0.95
high = 1.05

[[dimensions]]
kind = "uniform"
parameter = "noise_scale"
low = 0.5
high = 2.0
"""
GUARD_S = 120.0          # a guard against a hung campaign, not a wait


def _cli(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sim.cli", "campaign", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, **kw)


def _finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=GUARD_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, out, err


def _lines(out: Path) -> list[dict]:
    path = out / "results.jsonl"
    if not path.exists():
        return []
    text = path.read_text()
    return [json.loads(line) for line in text.splitlines(keepends=True) if line.endswith("\n")]


def _content(out: Path) -> dict[str, dict]:
    recs = _lines(out)
    ids = [r["id"] for r in recs]
    assert len(ids) == len(set(ids)), "a flight is recorded twice"
    return {r["id"]: {k: v for k, v in r.items() if k not in WALL} for r in recs}


def _wait_lines(proc, out: Path, n: int) -> None:
    t_end = time.monotonic() + GUARD_S
    while len(_lines(out)) < n:
        assert proc.poll() is None, f"the campaign ended before {n} flights: {proc.communicate()}"
        assert time.monotonic() < t_end, "no progress"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    d = tmp_path_factory.mktemp("campaign")
    laws = tmp_path_factory.mktemp("laws")          # a user's law, outside the package: its code goes to
    assert tiltsitl(["controller", "new", "mylaw", "--dir", str(laws)]) == 0       # every worker with the plans
    law = f"{laws / 'mylaw.py'}:Mylaw"
    short = d / "tiny.toml"
    short.write_text(SPEC.format(duration=2.0, n=6, law=law))
    longer = d / "longer.toml"
    longer.write_text(SPEC.format(duration=6.0, n=12, law=law))
    return d, short, longer


@pytest.fixture(scope="module")
def serial(spec):
    """The reference lines: the serial engine, in this (the test's) process."""
    d, short, longer = spec
    outs = {"sigint_before": signal.getsignal(signal.SIGINT)}
    for name, path in (("short", short), ("longer", longer)):
        out = d / f"serial-{name}"
        assert tiltsitl(["campaign", "run", str(path), "--engine", "serial", "--out", str(out), "--quiet",
                         "--no-plots"]) == 0
        outs[name] = out
    return outs


def test_serial_writes_every_flight_with_its_figures(serial):
    assert signal.getsignal(signal.SIGINT) is serial["sigint_before"]     # the in-process runs put it back
    recs = _lines(serial["short"])
    assert len(recs) == 18
    for r in recs:
        assert {"id", "law", "set", "sample", "delay_samples", "seed", "mass_scale", "noise_scale", "stable",
                "pos_err_max_m", "att_err_max_deg", "final_pos_err_m", "wall_time_s", "wall_s"} <= set(r)
        assert r["stable"] and 0.0 < r["pos_err_max_m"] < 0.5 and 0.95 <= r["mass_scale"] <= 1.05
    summary = json.loads((serial["short"] / "summary.json").read_text())
    assert summary["flights"] == 18 and summary["failed"] == [] and summary["engine"] == "serial"
    assert [(g["law"], g["n"], g["stable"]) for g in summary["groups"]] == [("fl", 6, 6), ("geometric", 6, 6),
                                                                            ("mylaw", 6, 6)]
    src = json.loads((serial["short"] / "campaign.json").read_text())["defining"]["laws"]["mylaw"]
    assert src["kind"] == "file" and src["path"].endswith("mylaw.py") and len(src["sha256"]) == 64


def _local_workers(pid: int) -> list[int]:
    """The pool's worker processes: the campaign's children (forked: their command line is the
    campaign's own), without multiprocessing's resource tracker."""
    return [p for p, ppid, cmd in processes() if ppid == pid and "resource_tracker" not in cmd]


def test_local_pool_gives_the_serial_lines_and_survives_a_killed_worker(spec, serial, tmp_path):
    """Two workers; one killed (SIGKILL) mid-campaign: its flight is flown again, every line is
    the serial run's, none twice."""
    _, _, longer = spec
    out = tmp_path / "killed"
    proc = _cli("run", str(longer), "--engine", "local", "--workers", "2", "--out", str(out), "--json")
    try:
        _wait_lines(proc, out, 2)
        workers = _local_workers(proc.pid)
        assert len(workers) == 2, workers
        os.kill(workers[0], signal.SIGKILL)
    finally:
        rc, stdout, err = _finish(proc)
    assert rc == 0, err
    s = json.loads(stdout)
    assert s["failed"] == [] and s["retried"] >= 1 and s["workers"] == 2 and s["engine"] == "local"
    assert _content(out) == _content(serial["longer"])
    assert (out / "envelope.png").stat().st_size > 10_000 and (out / "success.png").exists()


def test_ctrl_c_leaves_valid_results_and_resume_completes_them(spec, serial, tmp_path):
    _, _, longer = spec
    out = tmp_path / "interrupted"
    proc = _cli("run", str(longer), "--engine", "local", "--workers", "2", "--out", str(out), "--no-plots")
    try:
        _wait_lines(proc, out, 3)
        os.killpg(proc.pid, signal.SIGINT)                  # the terminal's Ctrl-C: the whole group
    finally:
        rc, _, err = _finish(proc)
    assert rc == 130, err
    assert "Traceback" not in err
    partial = _content(out)
    assert 3 <= len(partial) < 24
    hint = shlex.split(re.search(r"`tiltsitl (campaign resume [^`]+)`", err).group(1))   # the hint, exactly
    assert hint == ["campaign", "resume", str(out)], err
    assert tiltsitl(hint + ["--engine", "serial", "--quiet", "--no-plots"]) == 0
    assert _content(out) == _content(serial["longer"])


def test_resume_continues_the_campaign_in_its_folder_and_refuses_other_options(spec, tmp_path, capsys):
    """The options a run had (--n, --controller) come back from campaign.json; others are refused."""
    _, short, _ = spec
    out = tmp_path / "two"
    args = ["campaign", "run", str(short), "--engine", "serial", "--out", str(out), "--quiet", "--no-plots"]
    assert tiltsitl(args + ["--n", "2", "--controller", "geometric"]) == 0
    first = _content(out)
    assert len(first) == 2 and {r["law"] for r in first.values()} == {"geometric"}
    (out / "results.jsonl").write_text((out / "results.jsonl").read_text().splitlines(keepends=True)[0])
    capsys.readouterr()
    assert tiltsitl(args + ["--resume", "--n", "1"]) == 2              # not the campaign in the folder
    assert "was run with --n 2, not --n 1" in capsys.readouterr().err  # (a larger --n extends it)
    assert tiltsitl(args + ["--resume", "--controller", "fl"]) == 2
    assert "was run with --controller geometric, not --controller fl" in capsys.readouterr().err
    assert len(_content(out)) == 1                                     # refused: nothing flown, nothing lost
    assert tiltsitl(["campaign", "resume", str(out), "--engine", "serial", "--quiet", "--no-plots"]) == 0
    assert _content(out) == first                                      # the same two flights, not N = 3 x 3 laws
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["flights"], summary["done"], summary["flown"]) == (2, 2, 1)


def test_a_campaign_directory_is_not_overwritten_without_resume(serial, capsys):
    before = (serial["short"] / "results.jsonl").read_text()
    assert tiltsitl(["campaign", "run", "inertia", "--out", str(serial["short"]), "--quiet"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert tiltsitl(["campaign", "run", "inertia", "--out", str(serial["short"]), "--resume", "--quiet"]) == 2
    assert "a different campaign: " + str(serial["short"]) + " holds 'tiny'" in capsys.readouterr().err
    assert (serial["short"] / "results.jsonl").read_text() == before


def test_replay_reproduces_a_line_exactly(serial, tmp_path, capsys):
    line = _lines(serial["short"])[7]
    png = tmp_path / "flight.png"
    rrd = tmp_path / "flight.rrd"
    assert tiltsitl(["campaign", "replay", str(serial["short"]), line["id"], "--plot", str(png),
                     "--rrd", str(rrd)]) == 0
    assert "equals its line in results.jsonl exactly" in capsys.readouterr().out and png.stat().st_size > 10_000
    assert rrd.read_bytes()[:4] == b"RRF2" and rrd.stat().st_size > 10_000       # written by `tiltgcs replay`
    assert tiltsitl(["campaign", "replay", str(serial["short"]), "0123456789abcdef"]) == 2
    assert "no flight with id" in capsys.readouterr().err


def test_replay_says_when_a_line_differs(serial, tmp_path, capsys):
    """An edited figure is found (exit 1); edited coordinates do not hash to the id (exit 2)."""
    import shutil

    d = tmp_path / "edited"
    shutil.copytree(serial["short"], d)
    lines = (d / "results.jsonl").read_text().splitlines(keepends=True)
    rec = json.loads(lines[2])
    rec["pos_err_max_m"] += 1e-9
    lines[2] = json.dumps(rec) + "\n"
    (d / "results.jsonl").write_text("".join(lines))
    assert tiltsitl(["campaign", "replay", str(d), rec["id"]]) == 1
    assert "pos_err_max_m: recorded" in capsys.readouterr().out
    rec["mass_scale"] = 1.0
    lines[2] = json.dumps(rec) + "\n"
    (d / "results.jsonl").write_text("".join(lines))
    assert tiltsitl(["campaign", "replay", str(d), rec["id"]]) == 2
    assert "hash to" in capsys.readouterr().err


@pytest.fixture
def dask_cluster():
    """A real scheduler and two single-threaded workers, on 127.0.0.1, reaped afterwards."""
    pytest.importorskip("distributed")
    from sitl_helpers import free_port

    port = free_port()                                                    # free for TCP too
    dask = str(Path(sys.executable).with_name("dask"))
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    address = f"tcp://127.0.0.1:{port}"
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--host", "127.0.0.1", "--no-dashboard"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                          start_new_session=True))
        from distributed import Client

        t_end = time.monotonic() + GUARD_S
        while True:
            try:
                with Client(address, timeout="2s") as client:
                    client.wait_for_workers(2, timeout=GUARD_S)
                break
            except OSError:
                assert procs[0].poll() is None, "the dask scheduler exited (its port taken?)"
                assert time.monotonic() < t_end, "the scheduler did not come up"
        yield address, procs[1:]
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_dask_cluster_gives_the_serial_lines_and_survives_a_dead_worker(spec, serial, dask_cluster, tmp_path):
    _, _, longer = spec
    address, workers = dask_cluster
    # one `dask worker` (its nanny and its worker process) killed mid-campaign: the scheduler
    # gives its flight to the other worker; nothing lost, nothing twice
    out = tmp_path / "dask-killed"
    proc = _cli("run", str(longer), "--engine", "dask", "--address", address, "--out", str(out), "--json",
                "--no-plots")
    try:
        _wait_lines(proc, out, 2)
        os.killpg(workers[0].pid, signal.SIGKILL)
    finally:
        rc, stdout, err = _finish(proc)
    assert rc == 0, err
    s = json.loads(stdout)
    assert s["failed"] == [] and s["engine"] == "dask"
    assert _content(out) == _content(serial["longer"])


def test_a_pool_worker_dies_on_sigterm_under_the_campaigns_stop_handler():
    """``ProcessPoolExecutor`` cleans up a broken pool by ``terminate()`` (SIGTERM) of the other
    workers and then joins them. A worker forked from the campaign, whose process holds SIGTERM
    (``StopSignal``), would inherit that handler, live on, and hang the join forever when the
    killed worker died holding the task queue's lock (the killed-worker test above would hang
    at its guard). The workers' initializer gives SIGTERM back its
    default action."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    from autopilot.mavlink.shell import StopSignal
    from sim.campaign.engines import worker_init

    stop = StopSignal()
    pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"), initializer=worker_init)
    try:
        pid = pool.submit(os.getpid).result(timeout=GUARD_S)
        busy = pool.submit(time.sleep, 2 * GUARD_S)
        os.kill(pid, signal.SIGTERM)
        with pytest.raises(BrokenProcessPool):
            busy.result(timeout=GUARD_S)
        assert not stop.is_set()                 # the worker's SIGTERM was not the campaign's
    finally:
        if not busy.done():                      # the worker lived on (not reaped: still ours)
            os.kill(pid, signal.SIGKILL)
        pool.shutdown()
        stop.restore()
