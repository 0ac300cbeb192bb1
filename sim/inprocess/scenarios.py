"""In-process scenarios: a reference flight (``autopilot.references``) plus what the physics adds,
the initial state and the disturbances.

``disturbance``: F = [1, 1, 0] N (world) from 30 s and tau = [0, 0.1, 0] N m (body) from 60 s
(thesis §4.3, ``sim.world.THESIS_DISTURBANCE``). The other scenarios have none. See ``autopilot.references``
for the flights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.allocation import Allocator
from autopilot.references import REFERENCES, Reference, build_reference
from autopilot.rotation import rot_to_quat
from autopilot.trajectory import Trajectory
from sim.world import DISTURBANCES, StepDisturbance
from sim.model import PlantParams, initial_state


@dataclass(frozen=True)
class Scenario:
    ref: Reference
    disturbance: StepDisturbance | None = None

    @property
    def name(self) -> str:
        return self.ref.name

    @property
    def reference(self) -> Trajectory:
        return self.ref.trajectory

    @property
    def duration(self) -> float:
        return self.ref.duration

    @property
    def airborne(self) -> bool:
        return self.ref.airborne

    @property
    def start_rotation(self) -> np.ndarray:
        return self.ref.start_rotation

    def options_for(self, controller: str) -> dict:
        return self.ref.options_for(controller)

    def initial_state(self, truth: PlantParams, allocator: Allocator) -> np.ndarray:
        """On the ground with motors stopped, or in the air at the (belief) hover trim."""
        q = rot_to_quat(self.ref.start_rotation)
        if self.ref.airborne:
            return initial_state(truth, position=self.ref.start_position, quaternion=q,
                                 rotor_speed=allocator.trim.rotor_speed_rad_s, tilt=allocator.trim.tilt_rad)
        return initial_state(truth, position=self.ref.start_position, quaternion=q)


SCENARIOS = REFERENCES


def build_scenario(name: str) -> Scenario:
    return Scenario(build_reference(name), DISTURBANCES.get(name))
