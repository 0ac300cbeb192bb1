"""Measurement noise on the fed-back state, thesis Table 4.1 (white, zero mean, seeded).

The standard deviations are the table stored in ``params/noise.toml`` (``params.noise.TABLE_4_1``):
position n, e, d; velocity n, e, d; attitude roll, pitch, yaw (added to the Z-Y-X Euler angles
of the true attitude); body rates p, q, r. Every draw comes from the ``numpy.random.Generator``
passed in.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from autopilot.messages import VehicleState
from autopilot.rotation import euler_to_quat, quat_to_rot, rot_to_euler
from params.noise import TABLE_4_1 as _TABLE

#: Table 4.1 as arrays, keyed by the ``params.noise.MeasurementNoise`` field names
TABLE_4_1 = {k: np.array(v) for k, v in dataclasses.asdict(_TABLE).items()}


class ThesisNoise:
    """Adds Table 4.1 noise to a :class:`VehicleState`."""

    def __init__(self, rng: np.random.Generator, sigma: dict[str, np.ndarray] = TABLE_4_1):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("ThesisNoise needs a numpy.random.Generator (seeded by the caller)")
        self.rng = rng
        self.sigma = sigma

    def __call__(self, s: VehicleState) -> VehicleState:
        n = self.rng.standard_normal(12)
        eul = rot_to_euler(quat_to_rot(s.quaternion)) + self.sigma["euler_rad"] * n[6:9]
        # Table 4.1 has no acceleration noise; the accelerations pass unchanged
        return VehicleState(t=s.t, position=s.position + self.sigma["position_m"] * n[0:3],
                            velocity=s.velocity + self.sigma["velocity_m_s"] * n[3:6],
                            quaternion=euler_to_quat(*eul),
                            angular_velocity=s.angular_velocity + self.sigma["rate_rad_s"] * n[9:12],
                            acceleration=s.acceleration, angular_acceleration=s.angular_acceleration)
