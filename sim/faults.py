"""Actuator faults in the physics (the truth): a flight's schedule of ``params.faults`` applied to
the plant parameters and the commands, sample by sample (pure: no clock, no I/O).

How each fault acts on the model of ``sim.dynamics`` (the columns are ``sim.model``'s):

- ``motor N loss F``: thrust and drag torque times (1 - F) (``R_EFF``): a damaged propeller or
  a weak motor at the same speed;
- ``motor N off``: the motor is commanded to 0 rad/s whatever it is sent (``R_FAIL``), and the
  rotor spins down with its lag (1.2);
- ``motor N stuck``: the rotor speed stands where it is (``R_FAIL``);
- ``motor N slow K``: the motor's lag time constant (1.2) times K;
- ``servo N stuck``: the servo's states stand still (``SV_HOLD``), its output frozen where it
  was at the fault; ``servo N stuck A``: its command is A / DC gain (1.3) whatever it is sent,
  so it drives to A at its own speed and holds it;
- ``servo N rate R``: the output slews at most R (``SV_RATE``: the state derivative is scaled
  along its own direction when the output would move faster);
- ``servo N lag TAU``: the servo's command goes through a first-order lag
  ``c_f <- c + (c_f - c) exp(-T / TAU)`` once per sample of period T, from the command in
  force at the fault;
- ``ok`` restores the actuator.

A fault acts from the first sample at or after its time; a later fault of the same actuator
replaces the earlier one.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from params.faults import ActuatorFault, check_faults
from sim.model import R_EFF, R_FAIL, R_OFF, R_STUCK, R_TAU, SV_HOLD, SV_RATE, PlantParams


class PlantFaults:
    """The faults of one flight on the plant ``base`` (:meth:`apply` once per sample)."""

    def __init__(self, base: PlantParams, schedule: Sequence[ActuatorFault] = ()):
        self.base = base
        self.p = base
        self.pending = list(check_faults(schedule, base.airframe))
        self.active: dict[tuple[str, int], ActuatorFault] = {}
        self.log: list[tuple[float, ActuatorFault]] = []      #: (time, fault) as each took effect
        self._lag: dict[int, float] = {}                       # servo j -> its lagged command
        self._n_r = base.n_rotors
        af = base.airframe
        self._dc = [af.rotors[i].tilt.servo.dc_gain for i in af.tilting_rotors]

    @property
    def any(self) -> bool:
        """True once a fault acts or is scheduled (a healthy flight skips :meth:`apply`)."""
        return bool(self.pending or self.active)

    def inject(self, fault: ActuatorFault, t: float, u: np.ndarray) -> None:
        """Make ``fault`` act from ``t`` on (a MAVLink failure injection), whatever its own time."""
        self._activate(dataclasses.replace(fault, t_s=t), t, u)

    def apply(self, t: float, u: np.ndarray, dt: float) -> PlantParams:
        """At the sample of time ``t`` (s): the faults due take effect, the commands in ``u``
        (``sim.model`` layout) are rewritten in place as the faulty actuators take them (over
        the sample of length ``dt``), and the plant parameters to integrate with are returned."""
        while self.pending and self.pending[0].t_s <= t + 1e-9:
            self._activate(self.pending.pop(0), t, u)
        n_r = self._n_r
        for (unit, j), f in self.active.items():
            if unit != "servo":
                continue
            if f.kind == "stuck" and f.value is not None:
                u[n_r + j] = f.value / self._dc[j]
            elif f.kind == "lag":
                c = float(u[n_r + j])
                lagged = c + (self._lag[j] - c) * math.exp(-dt / f.value)
                self._lag[j] = lagged
                u[n_r + j] = lagged
        return self.p

    def _activate(self, fault: ActuatorFault, t: float, u: np.ndarray) -> None:
        key = fault.key
        if fault.kind == "ok":
            self.active.pop(key, None)
        else:
            self.active[key] = fault
        if fault.unit == "servo":
            self._lag.pop(fault.index, None)
            if fault.kind == "lag":
                self._lag[fault.index] = float(u[self._n_r + fault.index])
        self.p = self._params()
        self.log.append((t, fault))

    def _params(self) -> PlantParams:
        """The base parameters with every active fault's columns."""
        if not self.active:
            return self.base
        rot = self.base.rotor.copy()
        meta = self.base.servo_meta.copy()
        for (unit, i), f in self.active.items():
            if unit == "motor":
                if f.kind == "loss":
                    rot[i, R_EFF] = 1.0 - f.value
                elif f.kind == "off":
                    rot[i, R_FAIL] = R_OFF
                elif f.kind == "stuck":
                    rot[i, R_FAIL] = R_STUCK
                elif f.kind == "slow":
                    rot[i, R_TAU] *= f.value
            elif f.kind == "stuck" and f.value is None:
                meta[i, SV_HOLD] = 1.0
            elif f.kind == "rate":
                meta[i, SV_RATE] = f.value
        return dataclasses.replace(self.base, rotor=rot, servo_meta=meta)

    def describe(self) -> list[str]:
        """Each fault that took effect, ``"t = 10.000 s: motor 2 loss 30%"``."""
        return [f"t = {t:.3f} s: {f.describe()}" for t, f in self.log]
