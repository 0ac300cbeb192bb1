"""Measurement noise on the fed-back state, thesis Table 4.1 (white, zero mean, seeded).

The standard deviations are the table stored in ``params/noise.toml`` (``params.noise.TABLE_4_1``):
position n, e, d; velocity n, e, d; attitude roll, pitch, yaw (added to the Z-Y-X Euler angles
of the true attitude); body rates p, q, r. Every draw comes from the ``numpy.random.Generator``
passed in.
"""

from __future__ import annotations

import dataclasses

import numba as nb
import numpy as np

from autopilot.messages import VehicleState
from autopilot.rotation import JIT, euler_to_quat_nb, quat_to_rot_nb, rot_to_euler_nb
from params.noise import TABLE_4_1 as _TABLE

#: Table 4.1 as arrays, keyed by the ``params.noise.MeasurementNoise`` field names
TABLE_4_1 = {k: np.array(v) for k, v in dataclasses.asdict(_TABLE).items()}


@nb.njit(**JIT)
def _noisy(p, v, q, w, n, sigma, out):
    """The noisy state into ``out`` (position, velocity, quaternion, rates: 13): ``sigma`` and
    ``n`` are the 12 standard deviations and draws (position, velocity, roll/pitch/yaw, rates);
    the attitude's noise is added to its Z-Y-X Euler angles (one compiled call per sample)."""
    e = rot_to_euler_nb(quat_to_rot_nb(q))
    for i in range(3):
        out[i] = p[i] + sigma[i] * n[i]
        out[3 + i] = v[i] + sigma[3 + i] * n[3 + i]
        e[i] = e[i] + sigma[6 + i] * n[6 + i]
        out[10 + i] = w[i] + sigma[9 + i] * n[9 + i]
    qn = euler_to_quat_nb(e[0], e[1], e[2])
    for i in range(4):
        out[6 + i] = qn[i]


class ThesisNoise:
    """Adds Table 4.1 noise to a :class:`VehicleState`."""

    def __init__(self, rng: np.random.Generator, sigma: dict[str, np.ndarray] = TABLE_4_1):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("ThesisNoise needs a numpy.random.Generator (seeded by the caller)")
        self.rng = rng
        self.sigma = sigma
        self._sigma = np.ascontiguousarray(np.concatenate([sigma["position_m"], sigma["velocity_m_s"],
                                                           sigma["euler_rad"], sigma["rate_rad_s"]]), dtype=float)

    def __call__(self, s: VehicleState) -> VehicleState:
        out = np.empty(13)
        _noisy(s.position, s.velocity, s.quaternion, s.angular_velocity, self.rng.standard_normal(12), self._sigma,
               out)
        # Table 4.1 has no acceleration noise; the accelerations pass unchanged
        return VehicleState.of_arrays(s.t, out[0:3], out[3:6], out[6:10], out[10:13], s.acceleration,
                                      s.angular_acceleration)
