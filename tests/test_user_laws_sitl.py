"""Your own law behind MAVLink: the template, written outside the package and changed
by hand, flies the SITL's `eight` within the SITL's bounds; MAVSDK's own ``set_param_float``
changes one of its declared parameters mid-flight and the vehicle follows; a law that raises at
t = 3 s is replaced by the built-in hover law, which lands the vehicle, and every log is kept.
Each run is the real two processes; the waits are on their exit (simulated time) or on MAVSDK's
telemetry, bounded."""

import asyncio
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from sim.cli.main import main as tiltsitl
from law_helpers import write_mylaw, write_raiser
from sitl_helpers import children_of_this_process, free_port, mavsdk_plugins

pytestmark = pytest.mark.e2e

GUARD_S = 120.0


@pytest.fixture(scope="module")
def mylaw(tmp_path_factory):
    """The template with a declared altitude offset MYLAW_DZ added to the setpoint (by hand)."""
    return write_mylaw(tmp_path_factory.mktemp("laws"))


def _folder(logs) -> "Path":  # noqa: F821
    return next(p for p in logs.glob("????-??-??/*") if p.is_dir())


def test_the_template_flies_the_sitl_eight_within_the_bounds(mylaw, tmp_path, capsys):
    logs = tmp_path / "logs"
    assert tiltsitl(["run", "--controller", mylaw, "--scenario", "eight", "--metrics", "--json",
                     "--hil-port", str(free_port()), "--log-dir", str(logs), "--log", str(tmp_path / "sim.npz"),
                     "--autopilot-log", str(tmp_path / "autopilot.npz")]) == 0
    out = capsys.readouterr()
    m = json.loads(out.out)
    assert children_of_this_process() == []
    assert m["pos_err_max_m"] < 0.12 and m["att_err_max_deg"] < 9.0            # the demo's SITL bounds
    # the verdict against the eight's bounds: in the JSON and as the run's last line
    assert m["verdict"] == "stable" and m["bounds"] == {"pos_err_max_m": 0.5, "att_err_max_deg": 15.0,
                                                        "final_pos_err_m": 0.2}
    assert out.err.rstrip().splitlines()[-1] == "tiltsitl: verdict: stable (within 0.5 m, 15 deg, final 0.2 m)"
    run = json.loads((_folder(logs) / "run.json").read_text())
    assert run["controller"] == "mylaw" and run["law"]["kind"] == "file" and len(run["law"]["sha256"]) == 64
    assert (_folder(logs) / "law.py").read_text() == open(mylaw.rsplit(":", 1)[0]).read()


@pytest.mark.seconds(18)
@pytest.mark.realtime
def test_mavsdk_sets_a_declared_gain_mid_flight_and_the_vehicle_follows(mylaw, tmp_path):
    pytest.importorskip("mavsdk")
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    api = free_port()
    logs = tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--controller", mylaw, "--scenario",
                             "hover-attitude", "--speed", "4", "--hil-port", str(free_port()), "--no-gcs",
                             "--api", f"udpout:127.0.0.1:{api}", "--log-dir", str(logs), "--log",
                             str(tmp_path / "sim.npz")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    got = {}

    async def tune():
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{api}")
            system = await sdk.first_autopilot(timeout_s=60.0)
            assert system is not None, "no autopilot on the API port"
            with mavsdk_plugins(system, ParamAsync(system), TelemetryAsync(system)) as (param, tel):
                got["before"] = await param.get_param_float("MYLAW_DZ")
                async for att in tel.subscribe_attitude_euler():       # mid-flight: the tilted hover reached
                    if att.roll_deg > 14.0 and att.pitch_deg > 24.0:   # (roll 15, pitch 25 deg by t = 7 s)
                        break
                await param.set_param_float("MYLAW_DZ", -0.5)
                got["after"] = await param.get_param_float("MYLAW_DZ")
                got["wall"] = time.monotonic()

    try:
        asyncio.run(asyncio.wait_for(tune(), GUARD_S))
        out, _ = proc.communicate(timeout=GUARD_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            out, _ = proc.communicate()
    assert proc.returncode == 0, out[-3000:]
    assert children_of_this_process() == []
    assert got["before"] == 0.0 and got["after"] == pytest.approx(-0.5)
    sim = np.load(tmp_path / "sim.npz")
    t, z = sim["t"], sim["x"][:, 2]
    assert np.abs(z[(t > 1.0) & (t < 2.0)] + 2.5).max() < 0.05                  # before: the reference's 2.5 m
    assert np.abs(z[t > t[-1] - 3.0] + 3.0).max() < 0.05                      # after: 0.5 m higher


def test_a_law_that_raises_is_replaced_by_the_hover_law_which_lands(tmp_path, capsys):
    spec, where = write_raiser(tmp_path)
    logs = tmp_path / "logs"
    assert tiltsitl(["run", "--controller", spec, "--scenario", "hover-attitude",
                     "--hil-port", str(free_port()), "--log-dir", str(logs), "--log", str(tmp_path / "sim.npz"),
                     "--autopilot-log", str(tmp_path / "autopilot.npz")]) == 0
    out = capsys.readouterr().out
    assert (f"controller 'raiser' failed at t = 3.000 s: ZeroDivisionError: float division by zero ({where}); "
            "hover-hold flew from then on") in out, out
    folder = _folder(logs)
    ap, sim = np.load(tmp_path / "autopilot.npz"), np.load(tmp_path / "sim.npz")
    modes = [str(m) for m in ap["mode"]]
    t_land = float(ap["t"][modes.index("land")])
    assert 3.0 <= t_land < 3.1 and modes[-1] == "disarmed"                   # landing from the fault on
    assert abs(sim["x"][-1, 2]) < 0.05 and np.all(np.isfinite(sim["x"]))     # on the ground
    assert len(sim["t"]) > 0 and (folder / "api.tlog").exists() is False     # every log of the run is there
    assert {p.name for p in folder.iterdir()} >= {"flight.ulg", "run.json", "law.py"}
    assert json.loads((folder / "run.json").read_text())["simulated_s"] == pytest.approx(float(sim["t"][-1]), abs=0.03)
