"""External disturbances on the truth physics: force (world NED) and torque (body FRD)
schedules of simulation time, ``t -> (force N, torque N m)``.

``disturbance``: thesis §4.3, F = [1, 1, 0] N (world) from 30 s and tau = [0, 0.1, 0] N m
(body) from 60 s. Used by the in-process scenarios and by the physics process
(``python -m sim --disturbance``).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

Disturbance = Callable[[float], tuple[np.ndarray, np.ndarray]]


def thesis_disturbance(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Thesis §4.3: F = [1, 1, 0] N in the world frame from 30 s, tau = [0, 0.1, 0] N m body from 60 s."""
    zero = np.zeros(3)
    return (np.array([1.0, 1.0, 0.0]) if t >= 30.0 else zero), (np.array([0.0, 0.1, 0.0]) if t >= 60.0 else zero)


DISTURBANCES: dict[str, Disturbance] = {"disturbance": thesis_disturbance}
