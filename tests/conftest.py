"""Shared fixtures and the suite's tiers and schedule.

- Tiers: every test without the ``e2e`` or ``soak`` marker gets ``fast`` (``pytest -m fast``:
  the developer's loop); ``pytest -q`` runs ``fast`` and ``e2e`` (``soak`` only when asked for).
- Schedule (pytest-xdist, ``-n`` and ``--dist loadgroup`` in pyproject.toml): the end-to-end
  tests form three ``xdist_group``s (:func:`_groups`), each run by one worker one test after the
  other, so that they cannot starve each other: the CPU-bound ones (lockstep, process pools),
  and two halves of the ``realtime`` ones (the first with the tests of PX4's fixed ports). The
  in-memory tests go to whichever worker is free. Every end-to-end test takes its ports from
  its worker's own block (``sitl_helpers.free_port``).
- The numba kernels are compiled (or loaded) into their cache once, by the controlling process
  before any worker starts, in two processes at once (:func:`_compile_kernels`); every Python
  process a test starts imports the same installed package (``PYTHONSAFEPATH``), so it loads
  them from that cache.
- Every `tiltsitl run` of the session writes its run folder under a temporary directory
  ($TILTSITL_LOG_DIR), never into the work tree.
"""

import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

from autopilot.allocation import Allocator
from params import load_airframe
from sim.model import pack_params


_LOGS = tempfile.TemporaryDirectory(prefix="tiltsitl-logs-")
os.environ["TILTSITL_LOG_DIR"] = _LOGS.name
# every Python process a test starts (`python -m sim`, `-m autopilot`, `-m sim.cli`, `-c ...`)
# imports the installed package, as the tests do, never a checkout in its working directory
# (the clone CI runs in): one package, one numba kernel cache, compiled once (_compile_kernels)
os.environ["PYTHONSAFEPATH"] = "1"

#: two halves of the kernels' first compilation (about 48 s of one core on a fresh install, in
#: whichever tests come first): the flight stack's estimator, allocation and geometric laws; the
#: physics, the sensors and the other laws
_WARM_UP = (
    "from params import load_airframe\n"
    "from autopilot.core import FlightCore\n"
    "af = load_airframe('tiltarm')\n"
    "for law in ('geometric', 'geometric-int', 'fl'):\n"
    "    FlightCore(af, law)\n",
    "import numpy as np\n"
    "from params import load_airframe\n"
    "from autopilot.allocation import Allocator\n"
    "from autopilot.control import make_controller\n"
    "from autopilot.messages import VehicleState\n"
    "from autopilot.trajectory import hold\n"
    "from sim.model import pack_params, initial_state\n"
    "from sim.dynamics import advance, f, integrate\n"
    "from sim.sensors import NoiseSpec, Sensors\n"
    "af = load_airframe('tiltarm')\n"
    "p = pack_params(af)\n"
    "x = initial_state(p, position=(0.0, 0.0, -1.0))\n"
    "u = np.zeros(p.n_input)\n"
    "integrate(x, u, 1e-3, 4, p)\n"
    "advance(x, u, 1e-3, 4, p)\n"
    "Sensors(NoiseSpec(), np.random.default_rng(0), 9.81).measure_plant(x, u, p)\n"
    "state = VehicleState(t=0.0, position=np.zeros(3), velocity=np.zeros(3),\n"
    "                     quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3))\n"
    "for law in ('geometric-cone', 'hover-hold', 'fl-dynext', 'geometric-int'):\n"
    "    make_controller(law, af, Allocator(af)).update(state, hold((0.0, 0.0, -1.0))(0.0))\n",
)


def _compile_kernels() -> None:
    """Compile (or load) the numba kernels in two processes at once: on a fresh install it halves
    the compilation's wall time, which the tests would otherwise pay on one core one kernel at a
    time, in every worker; later each process loads them from the cache. A kernel that fails to
    compile here fails again, with its message, in its own tests."""
    # -P: the package the tests import (the installed one), not a checkout in the working directory
    procs = [subprocess.Popen([sys.executable, "-P", "-c", code], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for code in _WARM_UP]
    for proc in procs:
        proc.wait()


def pytest_configure(config):
    # the controlling process only (an xdist worker has ``workerinput``), and only to run tests
    if not hasattr(config, "workerinput") and not (config.option.collectonly or config.option.help):
        _compile_kernels()


#: the end-to-end tests in three groups, each run by one worker one test after the other, while
#: the other workers take the in-memory tests: the ones that keep a CPU busy (lockstep flights,
#: process pools), and two halves of the ``realtime`` ones (paced on the wall clock: mostly
#: waiting, but late when starved); PX4's fixed ports (4560, 14540, 14550) in the first half
CPU_GROUP, REALTIME_GROUPS = "e2e-cpu", ("e2e-realtime-0", "e2e-realtime-1")
PX4_PORT_MODULES = {"test_px4_experience.py"}


def _weight(item) -> float:
    """A rough share of wall time for balancing the real-time groups: the test's ``seconds``
    mark, else 20 s for a ``slow`` one and 5 s for the others."""
    mark = item.get_closest_marker("seconds")
    if mark is not None:
        return float(mark.args[0])
    return 20.0 if item.get_closest_marker("slow") else 5.0


def _waiting(item) -> bool:
    return item.get_closest_marker("e2e") is not None and (
        item.get_closest_marker("realtime") is not None or item.get_closest_marker("waits") is not None)


def _groups(items) -> None:
    """The real-time and waiting tests over the two real-time groups, the longest first, each to
    the group with the least so far (PX4's fixed ports: all in the first); every other
    end-to-end test in the CPU group."""
    waiting = [it for it in items if _waiting(it)]
    load = dict.fromkeys(REALTIME_GROUPS, 0.0)
    pinned = [it for it in waiting if it.path.name in PX4_PORT_MODULES]
    for item in pinned + sorted((it for it in waiting if it not in pinned), key=_weight, reverse=True):
        group = REALTIME_GROUPS[0] if item in pinned else min(load, key=load.get)
        load[group] += _weight(item)
        item.add_marker(pytest.mark.xdist_group(group))
    for item in items:
        if item.get_closest_marker("e2e") and not _waiting(item):
            item.add_marker(pytest.mark.xdist_group(CPU_GROUP))


@pytest.hookimpl(tryfirst=True)           # before the -m selection reads the markers
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("e2e") is None and item.get_closest_marker("soak") is None:
            item.add_marker(pytest.mark.fast)
    _groups(items)
    rank = {id(item): (item.get_closest_marker("slow") is None, item.get_closest_marker("e2e") is None, i)
            for i, item in enumerate(items)}
    items.sort(key=lambda item: rank[id(item)])


@pytest.fixture(scope="session")
def tiltarm():
    return load_airframe("tiltarm")


@pytest.fixture(scope="session")
def tandem():
    return load_airframe("tandem")


@pytest.fixture(scope="session")
def tiltarm_alloc(tiltarm):
    return Allocator(tiltarm)


@pytest.fixture(scope="session")
def tandem_alloc(tandem):
    return Allocator(tandem)


@pytest.fixture(scope="session")
def tiltarm_plant(tiltarm):
    return pack_params(tiltarm)


@pytest.fixture(scope="session")
def tandem_plant(tandem):
    return pack_params(tandem)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
