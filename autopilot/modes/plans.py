"""Plans the flight modes share: a plan is the setpoint as a function of (simulation) time.

- :func:`transition` - a rest-to-rest pose transition (take-off, HOLD, OFFBOARD steps, mission legs);
- :func:`hold_pose` - rest at a pose (HOLD, OFFBOARD entry);
- :func:`descent` - descend at a speed, levelling to the current yaw (LAND, FAILSAFE);
- :func:`shifted` - a reference flight on its own clock (TRAJECTORY);
- :func:`motion_end` - when a plan's motion is over;
- :func:`start_pose` - where a new plan starts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from autopilot.messages import Setpoint, VehicleState
from autopilot.rotation import rotation_angle, yaw_only
from autopilot.trajectory import (
    AttitudeSegments,
    QuinticPath,
    Trajectory,
    constant_attitude,
    quintic_integral,
    quintic_profile,
)

Plan = Callable[[float], Setpoint]


def transition(t0: float, p0, r0, p1, r1, speed: float, rate: float, t_min: float) -> Trajectory:
    """Rest-to-rest pose transition: a quintic in position (peak speed ``speed``: the quintic's
    peak is 1.875 d / T) and a quintic rotation (peak rate ``rate``), each at least ``t_min`` s."""
    p0 = tuple(float(v) for v in p0)
    p1 = tuple(float(v) for v in p1)
    d = math.dist(p0, p1)
    path = (QuinticPath(((t0, p0), (t0 + max(t_min, 1.875 * d / speed), p1))) if d > 1e-9
            else QuinticPath(((t0, p1),)))
    angle = rotation_angle(np.asarray(r0), np.asarray(r1))
    att = (AttitudeSegments(np.asarray(r0, float), ((t0, t0 + max(t_min, 1.875 * angle / rate), ("to", r1)),))
           if angle > 1e-9 else constant_attitude(r1))
    return Trajectory(path, att)


def hold_pose(t0: float, p, r, t_min: float) -> Trajectory:
    """Rest at the pose ``(p, r)`` from ``t0``."""
    return transition(t0, p, r, p, r, 1.0, 1.0, t_min)


def descent(t0: float, p0, r0, speed: float, z_floor: float, rate: float, t_min: float) -> Plan:
    """Descend at ``speed`` from ``p0`` down to ``z_floor`` (NED, below the ground so that the
    vehicle settles), levelling to the current yaw; quintic start so the velocity is smooth."""
    p0 = np.asarray(p0, float)
    level = yaw_only(np.asarray(r0))
    att = transition(t0, p0, r0, p0, level, 1.0, rate, t_min).attitude
    t_ramp = 1.0

    def plan(t: float) -> Setpoint:
        # velocity ramps 0 -> speed over t_ramp (quintic integral), then constant
        dz = speed * quintic_integral(t, t0, t0 + t_ramp)
        prof = quintic_profile(t, t0, t0 + t_ramp)
        vz, az = speed * prof[0], speed * prof[1]
        z = p0[2] + dz
        if z >= z_floor:
            z, vz, az = z_floor, 0.0, 0.0
        r, w, wd, _ = att(t)
        return Setpoint(t=t, position=np.array([p0[0], p0[1], z]), rotation=r,
                        velocity=np.array([0.0, 0.0, vz]), acceleration=np.array([0.0, 0.0, az]),
                        angular_velocity=w, angular_acceleration=wd)
    return plan


def shifted(traj: Trajectory, t: float, t0: float) -> Setpoint:
    """The reference at its own time t - t0, stamped with the flight's time t (a copy only when
    the stamps differ: a reference started at t0 = 0 is served as it is)."""
    sp = traj(t - t0)
    return sp if sp.t == t else dataclasses.replace(sp, t=t)


def motion_end(plan, t: float) -> float:
    """When a plan's motion (position and attitude) is over; ``t`` for a plan of another kind.
    The take-off hands over to HOLD and a mission leg counts as reached only then."""
    if not isinstance(plan, Trajectory):
        return t
    end = t
    if isinstance(plan.position, QuinticPath):
        end = max(end, max(w[0] for w in plan.position.waypoints))
    if isinstance(plan.attitude, AttitudeSegments) and plan.attitude.segments:
        end = max(end, max(seg[1] for seg in plan.attitude.segments))
    return end


def start_pose(last_sp: Setpoint | None, state: VehicleState) -> tuple[np.ndarray, np.ndarray]:
    """Where a new plan starts: the last setpoint's pose when it is near the vehicle (no
    jump in the setpoint), else the estimate."""
    if last_sp is not None and float(np.linalg.norm(last_sp.position - state.position)) < 1.0:
        return last_sp.position, last_sp.rotation
    return np.asarray(state.position), state.rotation
