"""Sensor emulation for the SITL: what the physics process measures and sends (pure, seeded).

Noise model (every draw from the ``numpy.random.Generator`` passed in; no global RNG):

- **Position source** (a motion-capture-like system at 50 Hz, sent as ODOMETRY): thesis Table 4.1
  white noise on position n, e, d (0.0011, 0.0009, 0.0013 m) and velocity (0.001, 0.001, 0.01
  m/s). Table 4.1's attitude and body-rate lines are the thesis' *estimator-level* errors; here
  attitude comes from the flight stack's own estimator, which must do at least as well (the
  acceptance bound 0.5 deg is below Table 4.1's 0.44-0.68 deg).
- **IMU** (HIL_SENSOR at the sensor rate, 250 Hz): documented defaults of a consumer MEMS IMU of
  the MPU-6000 / ICM-20602 class sampled at 250 Hz: gyro white noise 0.005 rad/s per sample
  and a constant bias drawn once per run with 0.005 rad/s std per axis (uncalibrated: the
  estimator learns it in flight); accelerometer white noise 0.05 m/s^2 per sample and a
  constant bias with 0.01 m/s^2 std per axis: the *residual* after the accelerometer calibration
  every autopilot runs (a raw ICM-20602 offset is up to 0.25 m/s^2). The residual matters: at a
  hover without yaw motion a horizontal accelerometer bias b is indistinguishable from a tilt
  of |b|/g, and the magnetometer turns a tilt error into about tan(63 deg) = 2x as much heading
  error; with 0.03 m/s^2 the hover attitude error alone is ~0.5 deg. Magnetometer white noise
  0.003 gauss; barometer altitude white noise 0.05 m (pressure follows it).
- ``noise="off"`` gives exact measurements (the same messages, zero noise, zero bias).

The ground truth (HIL_STATE_QUATERNION) never carries noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from autopilot.rotation import JIT, quat_to_rot_nb
from sim.dynamics import deriv_nb, unpack
from sim.model import S_NT, PlantParams
from params.errors import BadInput
from params.noise import TABLE_4_1

#: Earth field in NED (gauss) of the simulated world: 0.47 G, inclination 63 deg, declination
#: 2.5 deg. The flight stack carries its own belief of it (``autopilot.estimator.MAG_NED``).
MAG_NED = 0.47 * np.array([np.cos(np.radians(63)) * np.cos(np.radians(2.5)),
                           np.cos(np.radians(63)) * np.sin(np.radians(2.5)),
                           np.sin(np.radians(63))])


#: how many standard normals :class:`Sensors` draws at once (a block is 32 kB)
NORMAL_BLOCK = 4096


@dataclass(frozen=True)
class NoiseSpec:
    """Standard deviations of the sensor noise (SI; see the module docstring)."""

    position_m: tuple[float, float, float] = TABLE_4_1.position_m         # params/noise.toml
    velocity_m_s: tuple[float, float, float] = TABLE_4_1.velocity_m_s     # params/noise.toml
    gyro_rad_s: float = 0.005
    gyro_bias_rad_s: float = 0.005
    accel_m_s2: float = 0.05
    accel_bias_m_s2: float = 0.01
    mag_gauss: float = 0.003
    baro_alt_m: float = 0.05

    @classmethod
    def named(cls, name: str) -> "NoiseSpec":
        if name == "default":
            return cls()
        if name == "off":
            return cls((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        raise BadInput(f"unknown noise model {name!r}: expected 'default' or 'off'")


@dataclass(frozen=True)
class ImuReading:
    accel: np.ndarray      #: specific force, body FRD, m/s^2 (-g on z at rest, level)
    gyro: np.ndarray       #: body rates, FRD, rad/s
    mag: np.ndarray        #: field in body FRD, gauss
    baro_alt_m: float      #: pressure altitude above the local origin, m (up)


@nb.njit(**JIT)
def _measure(x, xdot, g, noise, sigma, gyro_bias, accel_bias, mag_ned):
    """One compiled pass: [true specific force (3), accel, gyro, mag (3 each), baro alt] =
    13 values; the truth's specific force comes out too (HIL_STATE_QUATERNION reports it)."""
    r = quat_to_rot_nb(x[6:10])
    a = np.array([xdot[3], xdot[4], xdot[5] - g])
    out = np.empty(13)
    for i in range(3):
        f = r[0, i] * a[0] + r[1, i] * a[1] + r[2, i] * a[2]          # R^T (a - g e3)
        m = r[0, i] * mag_ned[0] + r[1, i] * mag_ned[1] + r[2, i] * mag_ned[2]
        out[i] = f
        out[3 + i] = f + accel_bias[i] + sigma[i] * noise[i]
        out[6 + i] = x[10 + i] + gyro_bias[i] + sigma[3 + i] * noise[3 + i]
        out[9 + i] = m + sigma[6 + i] * noise[6 + i]
    out[12] = -x[2] + sigma[9] * noise[9]
    return out



@nb.njit(**JIT)
def _measure_plant(x, u, blob, contact, g, noise, sigma, gyro_bias, accel_bias, mag_ned):
    """:func:`_measure` of the derivative f(x, u) (``sim.dynamics``; the plant's one array
    ``PlantParams.blob``), in the same compiled call."""
    scal, rot, inertia, inertia_inv, sa, sb, sc, smeta = unpack(blob)
    xdot = np.empty(x.shape[0])
    deriv_nb(x, u, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, xdot, contact,
             np.empty((2, max(int(scal[S_NT]), 1))))
    return _measure(x, xdot, g, noise, sigma, gyro_bias, accel_bias, mag_ned)


class Sensors:
    """Noisy measurements of a state ``x`` (layout of ``sim.model``) and its derivative."""

    def __init__(self, spec: NoiseSpec, rng: np.random.Generator, gravity: float):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("Sensors needs a numpy.random.Generator (seeded by the caller)")
        self.spec = spec
        self.rng = rng                  #: the sensors' own: every draw of it goes through :meth:`_normals`
        self.g = gravity
        self.gyro_bias = spec.gyro_bias_rad_s * rng.standard_normal(3)
        self.accel_bias = spec.accel_bias_m_s2 * rng.standard_normal(3)
        self._block = np.empty(0)
        self._k = 0
        self._pos_sigma = np.concatenate([spec.position_m, spec.velocity_m_s])
        self._imu_sigma = np.concatenate([np.full(3, spec.accel_m_s2), np.full(3, spec.gyro_rad_s),
                                          np.full(3, spec.mag_gauss), [spec.baro_alt_m]])

    def _normals(self, n: int) -> np.ndarray:
        """The generator's next ``n`` standard normals, from blocks of :data:`NORMAL_BLOCK` drawn at
        once: ``standard_normal`` fills its array one draw after the other, so the numbers and
        their order are those of ``n`` at a time (tests/test_speed_paths.py), at a tenth of the
        per-call cost."""
        k = self._k
        if k + n > self._block.shape[0]:
            self._block = np.concatenate([self._block[k:], self.rng.standard_normal(NORMAL_BLOCK)])
            k = 0
        self._k = k + n
        return self._block[k:k + n]

    def imu(self, x: np.ndarray, xdot: np.ndarray) -> ImuReading:
        """Accelerometer R^T (a - g e3) + bias + noise; gyro omega + bias + noise; mag R^T m + noise."""
        return self.measure(x, xdot)[0]

    def measure(self, x: np.ndarray, xdot: np.ndarray) -> tuple[ImuReading, np.ndarray]:
        """(the IMU reading, the true specific force in body FRD) in one compiled pass."""
        o = self.measure_array(x, xdot)
        return ImuReading(accel=o[3:6], gyro=o[6:9], mag=o[9:12], baro_alt_m=float(o[12])), o[0:3]

    def measure_array(self, x: np.ndarray, xdot: np.ndarray) -> np.ndarray:
        """:meth:`measure` as one array (no reading object, for per-sample loops): the true
        specific force [0:3], accelerometer [3:6], gyro [6:9], magnetometer [9:12], barometric
        altitude [12]; the same draws."""
        return _measure(x, xdot, self.g, self._normals(10), self._imu_sigma, self.gyro_bias,
                        self.accel_bias, MAG_NED)

    def measure_plant(self, x: np.ndarray, u: np.ndarray, p: PlantParams, ground: bool = True) -> np.ndarray:
        """:meth:`measure_array` of the state ``x`` under the input ``u`` (its derivative
        ``sim.dynamics.f(x, u, p, ground)`` is formed in the same compiled call: the physics'
        per-sample path); ``x`` and ``u`` must be float64 arrays of the airframe's sizes, as the
        physics' own are (not checked here: see ``sim.dynamics.f``)."""
        return _measure_plant(x, u, p.blob, ground, self.g, self._normals(10), self._imu_sigma, self.gyro_bias,
                              self.accel_bias, MAG_NED)

    def position(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position NED m, velocity NED m/s) of the position source, Table 4.1 noise."""
        n = self._pos_sigma * self._normals(6)
        return x[0:3] + n[0:3], x[3:6] + n[3:6]
