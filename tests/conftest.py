"""Shared fixtures: shipped airframes, their allocators and packed physics parameters; every
`tiltsitl run` of the session writes its run folder under a temporary directory
($TILTSITL_LOG_DIR), never into the work tree. Before the first test the numba kernels are
compiled into their cache by two processes at once (:func:`_compiled_kernels`)."""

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
    "from sim.dynamics import f, integrate\n"
    "from sim.sensors import NoiseSpec, Sensors\n"
    "af = load_airframe('tiltarm')\n"
    "p = pack_params(af)\n"
    "x = initial_state(p, position=(0.0, 0.0, -1.0))\n"
    "u = np.zeros(p.n_input)\n"
    "integrate(x, u, 1e-3, 4, p)\n"
    "Sensors(NoiseSpec(), np.random.default_rng(0), 9.81).measure_plant(x, u, p)\n"
    "state = VehicleState(t=0.0, position=np.zeros(3), velocity=np.zeros(3),\n"
    "                     quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3))\n"
    "for law in ('geometric-cone', 'hover-hold', 'fl-dynext'):\n"
    "    make_controller(law, af, Allocator(af)).update(state, hold((0.0, 0.0, -1.0))(0.0))\n",
)


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels():
    """Compile (or load) the numba kernels before the first test, in two processes at once: on
    a fresh install it halves the compilation's wall time, which the tests would otherwise pay
    on one core one kernel at a time; later each process loads them from the cache. A kernel
    that fails to compile here fails again, with its message, in its own tests."""
    # -P: the package the tests import (the installed one), not a checkout in the working directory
    procs = [subprocess.Popen([sys.executable, "-P", "-c", code], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for code in _WARM_UP]
    for proc in procs:
        proc.wait()
    yield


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
