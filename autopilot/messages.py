"""Typed messages between flight-stack modules (frozen, timestamped, SI, frames in the docs).

Like PX4's ``msg/*.msg``: every field documents its unit and frame. Time ``t`` is simulation
time in seconds, never the wall clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from autopilot.rotation import quat_to_rot


@dataclass(frozen=True, eq=False)
class VehicleState:
    """The state the controllers feed back (truth in-process, the estimate in the SITL)."""

    t: float                        #: s, simulation time of the sample
    position: np.ndarray            #: m, world NED
    velocity: np.ndarray            #: m/s, world NED
    quaternion: np.ndarray          #: (w, x, y, z), body FRD -> world NED
    angular_velocity: np.ndarray    #: rad/s, body FRD
    acceleration: np.ndarray | None = None          #: m/s^2, world NED, if measured
    angular_acceleration: np.ndarray | None = None  #: rad/s^2, body FRD, if measured

    def __post_init__(self):
        _as_float_fields(self, ("position", "velocity", "quaternion", "angular_velocity",
                                "acceleration", "angular_acceleration"))

    @classmethod
    def of_arrays(cls, t: float, position: np.ndarray, velocity: np.ndarray, quaternion: np.ndarray,
                  angular_velocity: np.ndarray, acceleration: np.ndarray | None = None,
                  angular_acceleration: np.ndarray | None = None) -> "VehicleState":
        """A state from arrays the caller guarantees are C-contiguous float64 and its own (e.g.
        views of one fresh copy of the estimator's output): the same object as the constructor
        builds, without its conversions (the flight core's per-tick path)."""
        s = object.__new__(cls)
        d = s.__dict__                 # the fields set as the frozen constructor sets them, 3x cheaper
        d["t"] = float(t)
        d["position"] = position
        d["velocity"] = velocity
        d["quaternion"] = quaternion
        d["angular_velocity"] = angular_velocity
        d["acceleration"] = acceleration
        d["angular_acceleration"] = angular_acceleration
        return s

    @property
    def rotation(self) -> np.ndarray:
        """Rotation matrix body FRD -> world NED."""
        return quat_to_rot(self.quaternion)


def _zeros3() -> np.ndarray:
    return np.zeros(3)


def _f64(a):
    """A C-contiguous float64 array (the compiled laws need exactly that), cheaply."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


def _as_float_fields(obj, names) -> None:
    for n in names:
        v = getattr(obj, n)
        if v is not None:
            w = _f64(v)
            if w is not v:
                object.__setattr__(obj, n, w)


@dataclass(frozen=True, eq=False)
class Setpoint:
    """A pose trajectory sample: where the vehicle should be, and its derivatives."""

    t: float                                                  #: s, simulation time
    position: np.ndarray                                      #: m, world NED
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))  #: body FRD -> NED
    velocity: np.ndarray = field(default_factory=_zeros3)     #: m/s, world NED
    acceleration: np.ndarray = field(default_factory=_zeros3)  #: m/s^2, world NED
    jerk: np.ndarray = field(default_factory=_zeros3)         #: m/s^3, world NED
    snap: np.ndarray = field(default_factory=_zeros3)         #: m/s^4, world NED
    angular_velocity: np.ndarray = field(default_factory=_zeros3)      #: rad/s, body FRD (desired body)
    angular_acceleration: np.ndarray = field(default_factory=_zeros3)  #: rad/s^2, body FRD
    angular_jerk: np.ndarray = field(default_factory=_zeros3)          #: rad/s^3, body FRD
    armed: bool = True                                        #: motors may spin

    def __post_init__(self):
        _as_float_fields(self, ("position", "rotation", "velocity", "acceleration", "jerk", "snap",
                                "angular_velocity", "angular_acceleration", "angular_jerk"))


@dataclass(frozen=True, eq=False)
class WrenchSetpoint:
    """A wrench request for the allocation: body FRD force (N) and moment (N*m) at the CG."""

    t: float
    force: np.ndarray
    torque: np.ndarray

    @classmethod
    def of_vector(cls, t: float, vector: np.ndarray) -> "WrenchSetpoint":
        """A request from one float64 6-vector the caller gives away (a compiled law's output):
        ``force`` and ``torque`` are its views, :attr:`vector` is it (no copy per tick)."""
        s = object.__new__(cls)
        d = s.__dict__
        d["t"] = t
        d["force"] = vector[0:3]
        d["torque"] = vector[3:6]
        d["_vector"] = vector
        return s

    @property
    def vector(self) -> np.ndarray:
        """(Fx, Fy, Fz, L, M, N), the allocation's row order."""
        v = self.__dict__.get("_vector")
        return np.concatenate([self.force, self.torque]) if v is None else v


@dataclass(frozen=True, eq=False)
class ActuatorSetpoint:
    """Actuator-level command of a law that does its own mixing (``fl-dynext``): rotor speeds
    (rad/s) and tilt angles (rad), for the allocation's ``from_actuators``."""

    t: float
    rotor_speed_rad_s: np.ndarray
    tilt_rad: np.ndarray
