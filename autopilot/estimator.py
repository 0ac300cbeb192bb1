"""State estimation: a 15-state error-state (multiplicative) EKF fusing IMU, magnetometer and a
motion-capture-like position/velocity source into a :class:`~autopilot.messages.VehicleState`.

Error-state EKF (Solà 2017, 'Quaternion kinematics for the error-state Kalman filter', §5-7).

Frames and units: world NED, body FRD, SI, radians; quaternions (w, x, y, z) map body -> world
(``v_ned = R v_frd``); gravity is ``+g e3`` (NED down). Time ``t`` is simulation time (s).

Nominal state ``x`` (16 floats): position p (NED, m), velocity v (NED, m/s), attitude q (body ->
NED), gyro bias b_g (body, rad/s), accelerometer bias b_a (body, m/s^2).

Error state (15): ``dp, dv`` (NED), ``dtheta`` (body, local: ``R = R_hat (I + [dtheta]x)``),
``db_g``, ``db_a``; covariance ``P`` (15 x 15) in that order.

Measurement models:

- IMU, the *input* (an INS, not a gravity-vector complementary filter): the accelerometer
  measures the specific force ``f = R^T (a - g e3) + b_a + n_a``, the gyro ``w + b_g + n_g``.
  Kinematics ``p' = v``, ``v' = R (f - b_a) + g e3``, ``q' = q (x) (0, (w - b_g) / 2)``, biases
  random walks. The nominal state is integrated with the trapezoid of the previous and the
  current sample (second order), the error state with the first-order discrete Jacobian of
  Solà §5.4.3 / §7: ``dv += (-R [f - b_a]x dtheta - R db_a) dt``,
  ``dtheta <- Exp((w - b_g) dt)^T dtheta - db_g dt``. The accelerometer never corrects the
  attitude as a gravity reference; roll and pitch (and the biases) become observable through
  the position/velocity updates, which is right while the vehicle accelerates.
- Magnetometer, ``m = R^T m_ned + n_m`` (gauss, body), fused every IMU sample. Two modes
  (:attr:`EstimatorConfig.mag_fusion`):

  * ``"3axis"`` (default): the full 3-D model ``h = R_hat^T m_ned``, ``H_dtheta =
    [R_hat^T m_ned]x``: the consistent model for a known, undisturbed field (the
    simulation's case); it also helps separate tilt from a horizontal accelerometer bias.
  * ``"heading"`` (PX4 EKF2's heading fusion): a scalar yaw observation. The measured field
    is rotated into NED with the estimated attitude, the innovation is the declination minus
    its horizontal heading, ``H = e3^T R_hat`` (rotation about world down only), noise
    ``mag_std / |m_ned,h|``. Magnetic disturbances (motor currents) then cannot tilt the
    estimate, but a tilt error about magnetic north leaks into the heading ``tan(inclination)``
    times (x2 at 63 deg). The update is skipped where the measured horizontal field is below
    20 % of the reference's (near +-90 deg pitch, or a bad sensor).
- Position source, ``(p, v) + n``, 6 measurements, ``H = [I_6 0]``; the sample is fused at
  the IMU time it accompanies.

Observability: while the vehicle flies (accelerates and yaws) all 15 states are observable.
At rest a horizontal accelerometer bias ``b`` is indistinguishable from a tilt of ``|b| / g``
(0.3 deg for 0.05 m/s^2): in ``"heading"`` mode both tilt/bias directions stay unobservable,
in ``"3axis"`` mode one (a rotation about the field direction traded against the bias) does.
How the filter splits such an error is set by the priors ``init_tilt_std``/``init_yaw_std``
against ``init_accel_bias_std``.

Covariance: ``P <- F P F^T + Q`` (exploiting the sparsity of F), Joseph-form updates
``(I - K H) P (I - K H)^T + K R K^T`` (products ordered to use H's block structure), the ESKF
reset ``G = I - [dtheta / 2]x`` on the attitude block (Solà §7.2), and an explicit
symmetrisation after each step. No innovation gating: every finite sample is fused.

Initialization (TRIAD-like, gravity as the primary vector): the first :meth:`Estimator.update`
that carries both an IMU and a position sample sets roll and pitch from the accelerometer
assuming it measures ``-g e3`` rotated into the body (the vehicle near rest, biases 0), the yaw
from the tilt-compensated magnetometer heading against the declination of ``m_ned``, position
and velocity from the position sample, biases 0. Earlier IMU-only samples only advance the
clock.

Process noise ``Q`` per IMU step: ``(accel_std dt)^2`` on dv, ``(gyro_std dt)^2`` on dtheta
(``*_std`` are per-sample standard deviations at the IMU rate), ``walk^2 dt`` on the biases.

The kernels are numba ``njit(cache=True)`` on plain float64 arrays; the wrapper only checks the
clock and dispatches. Pure maths: no files, sockets, clock or RNG.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from autopilot.messages import VehicleState
from params.noise import TABLE_4_1
from autopilot.rotation import JIT, euler_to_quat, quat_exp, quat_mul, quat_to_rot, quat_to_rot_nb
from params.errors import TiltsitlError

#: public names only the tests use: inspections of the filter's state (docs/architecture.md §4)
DIAGNOSTICS = ("Estimator.covariance_diagonal",)


class RejectedSample(TiltsitlError, ValueError):
    """A sample :meth:`Estimator.update` refuses by design, the filter left unchanged: non-finite
    values, an IMU interval not > 0 (or beyond ``max_dt``), a position sample off the IMU's time,
    no direction to initialize from. The caller counts it and goes on; any other exception of the
    update is a bug and goes through. (A ValueError too, as the update's refusals always were.)"""


#: Earth field in NED (gauss): 0.47 G, inclination 63 deg, declination 2.5 deg (the field the
#: simulation's magnetometer measures; read-only)
MAG_NED = 0.47 * np.array([math.cos(math.radians(63)) * math.cos(math.radians(2.5)),
                           math.cos(math.radians(63)) * math.sin(math.radians(2.5)),
                           math.sin(math.radians(63))])
MAG_NED.setflags(write=False)

N_ERR = 15
N_NOM = 16

# entries of the packed parameter vector
_G, _SG, _SA, _SBG, _SBA, _RMAG, _RHEAD, _DECL, _MH, _MODE = range(10)
_MNED = 10        # 10:13 mag_ned
_RPOS = 13        # 13:19 position (3) and velocity (3) measurement variances
_NPRM = 19

_MODES = {"3axis": 0.0, "heading": 1.0}
_ERR_NONFINITE = 1


def _f64_3(v, name: str) -> np.ndarray:
    """A writeable C-contiguous float64 3-vector (one kernel signature: a read-only array would
    trigger a second multi-second numba compilation in the loop)."""
    if not (type(v) is np.ndarray and v.dtype == np.float64 and v.flags.c_contiguous
            and v.flags.writeable):
        v = np.array(v, dtype=np.float64)
    if v.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {v.shape}")
    return v


@dataclass(frozen=True, eq=False)
class ImuSample:
    """One IMU sample (body FRD). Non-finite values are accepted here and refused by the filter."""

    t: float            #: s, simulation time
    accel: np.ndarray   #: m/s^2, specific force R^T (a - g e3), body FRD ((0, 0, -g) level at rest)
    gyro: np.ndarray    #: rad/s, body FRD
    mag: np.ndarray     #: gauss, magnetic field in body FRD

    def __post_init__(self):
        object.__setattr__(self, "t", float(self.t))
        for n in ("accel", "gyro", "mag"):
            object.__setattr__(self, n, _f64_3(getattr(self, n), n))


@dataclass(frozen=True, eq=False)
class PositionSample:
    """A motion-capture-like sample: position and velocity in world NED."""

    t: float               #: s, simulation time (that of the IMU sample it accompanies)
    position: np.ndarray   #: m, world NED
    velocity: np.ndarray   #: m/s, world NED

    def __post_init__(self):
        object.__setattr__(self, "t", float(self.t))
        for n in ("position", "velocity"):
            object.__setattr__(self, n, _f64_3(getattr(self, n), n))


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise model and priors. ``*_std`` of the sensors are per-sample standard deviations at
    the IMU rate; bias walks are random-walk densities (unit per sqrt(s))."""

    gyro_std: float = 0.005                 #: rad/s, white noise per sample
    gyro_bias_walk: float = 1e-4            #: rad/s/sqrt(s)
    accel_std: float = 0.05                 #: m/s^2, white noise per sample
    accel_bias_walk: float = 1e-3           #: m/s^2/sqrt(s)
    mag_std: float = 0.003                  #: gauss, per axis
    #: m, NED, position source noise (thesis Table 4.1)
    position_std: tuple[float, float, float] = TABLE_4_1.position_m
    #: m/s, NED, velocity noise of the position source (thesis Table 4.1)
    velocity_std: tuple[float, float, float] = TABLE_4_1.velocity_m_s
    init_position_std: float = 0.01         #: m
    init_velocity_std: float = 0.05         #: m/s
    init_tilt_std: float = 0.05             #: rad, roll/pitch after the accelerometer levelling
    init_yaw_std: float = 0.2               #: rad, after the magnetometer heading
    init_gyro_bias_std: float = 0.02        #: rad/s
    #: m/s^2; at rest it sets how a tilt and a horizontal bias share an innovation
    init_accel_bias_std: float = 0.05
    #: gauss, NED, reference Earth field
    mag_ned: tuple[float, float, float] = tuple(float(v) for v in MAG_NED)
    mag_fusion: str = "3axis"               #: "3axis" or "heading" (see the module docstring)
    #: IMU samples averaged for the initial levelling and heading (at rest; 25 = 0.1 s at 250 Hz):
    #: one sample's accelerometer noise (0.05 m/s^2) would leave ~0.3 deg of tilt error, part of
    #: which (tilt + heading about the field) is not observable in a hover without yaw motion
    init_samples: int = 1
    max_dt: float = 0.1                     #: s, largest IMU interval propagated
    pos_time_tolerance: float = 1e-3        #: s, allowed |pos.t - imu.t|

    def __post_init__(self):
        pos = ("gyro_std", "gyro_bias_walk", "accel_std", "accel_bias_walk", "mag_std",
               "init_position_std", "init_velocity_std", "init_tilt_std", "init_yaw_std",
               "init_gyro_bias_std", "init_accel_bias_std", "max_dt", "pos_time_tolerance")
        for n in pos:
            v = getattr(self, n)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"EstimatorConfig.{n} must be finite and > 0, got {v!r}")
        if not (isinstance(self.init_samples, int) and self.init_samples >= 1):
            raise ValueError(f"EstimatorConfig.init_samples must be an int >= 1, got {self.init_samples!r}")
        for n in ("position_std", "velocity_std"):
            v = np.asarray(getattr(self, n), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
                raise ValueError(f"EstimatorConfig.{n} must be 3 finite values > 0, got {v!r}")
        m = np.asarray(self.mag_ned, dtype=float)
        if m.shape != (3,) or not np.all(np.isfinite(m)) or math.hypot(m[0], m[1]) <= 0.0:
            raise ValueError(f"EstimatorConfig.mag_ned needs a finite horizontal component, "
                             f"got {m!r}")
        if self.mag_fusion not in _MODES:
            raise ValueError(f"EstimatorConfig.mag_fusion must be one of {sorted(_MODES)}, "
                             f"got {self.mag_fusion!r}")


# -- kernels --------------------------------------------------------------------------------

@nb.njit(**JIT)
def _normalize_into(q, x):
    n = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    for i in range(4):
        x[6 + i] = q[i] * n


@nb.njit(**JIT)
def _symmetrize(P):
    for i in range(N_ERR):
        for j in range(i + 1, N_ERR):
            s = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = s
            P[j, i] = s


@nb.njit(**JIT)
def _propagate(x, P, last, f, w, dt, prm):
    """Nominal-state integration (trapezoid) and ``P <- F P F^T + Q`` over ``dt``."""
    r0 = quat_to_rot_nb(x[6:10])
    f0 = np.empty(3)
    f1 = np.empty(3)
    wd = np.empty(3)
    for i in range(3):
        f0[i] = last[i] - x[13 + i]
        f1[i] = f[i] - x[13 + i]
        wd[i] = (0.5 * (last[3 + i] + w[i]) - x[10 + i]) * dt
    dq = quat_exp(wd[0], wd[1], wd[2])
    q1 = quat_mul(x[6:10], dq)
    _normalize_into(q1, x)
    r1 = quat_to_rot_nb(x[6:10])
    g = prm[_G]
    for i in range(3):
        a = 0.5 * (r0[i, 0] * f0[0] + r0[i, 1] * f0[1] + r0[i, 2] * f0[2]
                   + r1[i, 0] * f1[0] + r1[i, 1] * f1[1] + r1[i, 2] * f1[2])
        if i == 2:
            a += g
        x[i] += (x[3 + i] + 0.5 * a * dt) * dt
        x[3 + i] += a * dt
    for i in range(3):
        last[i] = f[i]
        last[3 + i] = w[i]

    # error-state transition blocks: A = -R [f]x dt (dv/dtheta), B = -R dt (dv/db_a),
    # G = Exp(w dt)^T (dtheta/dtheta); dp/dv = I dt, dtheta/db_g = -I dt
    fa0 = 0.5 * (f0[0] + f1[0])
    fa1 = 0.5 * (f0[1] + f1[1])
    fa2 = 0.5 * (f0[2] + f1[2])
    A = np.empty((3, 3))
    B = np.empty((3, 3))
    for i in range(3):
        A[i, 0] = -dt * (r0[i, 1] * fa2 - r0[i, 2] * fa1)
        A[i, 1] = -dt * (r0[i, 2] * fa0 - r0[i, 0] * fa2)
        A[i, 2] = -dt * (r0[i, 0] * fa1 - r0[i, 1] * fa0)
        for k in range(3):
            B[i, k] = -dt * r0[i, k]
    Gt = quat_to_rot_nb(dq)   # G = Gt^T, so G[i, k] = Gt[k, i]

    M = np.empty((N_ERR, N_ERR))   # M = F P
    for j in range(N_ERR):
        for i in range(3):
            M[i, j] = P[i, j] + dt * P[3 + i, j]
            M[3 + i, j] = (P[3 + i, j]
                           + A[i, 0] * P[6, j] + A[i, 1] * P[7, j] + A[i, 2] * P[8, j]
                           + B[i, 0] * P[12, j] + B[i, 1] * P[13, j] + B[i, 2] * P[14, j])
            M[6 + i, j] = (Gt[0, i] * P[6, j] + Gt[1, i] * P[7, j] + Gt[2, i] * P[8, j]
                           - dt * P[9 + i, j])
            M[9 + i, j] = P[9 + i, j]
            M[12 + i, j] = P[12 + i, j]
    for i in range(N_ERR):          # P = M F^T
        for c in range(3):
            P[i, c] = M[i, c] + dt * M[i, 3 + c]
            P[i, 3 + c] = (M[i, 3 + c]
                           + A[c, 0] * M[i, 6] + A[c, 1] * M[i, 7] + A[c, 2] * M[i, 8]
                           + B[c, 0] * M[i, 12] + B[c, 1] * M[i, 13] + B[c, 2] * M[i, 14])
            P[i, 6 + c] = (Gt[0, c] * M[i, 6] + Gt[1, c] * M[i, 7] + Gt[2, c] * M[i, 8]
                           - dt * M[i, 9 + c])
            P[i, 9 + c] = M[i, 9 + c]
            P[i, 12 + c] = M[i, 12 + c]
    qv = (prm[_SA] * dt) ** 2
    qt = (prm[_SG] * dt) ** 2
    qbg = prm[_SBG] ** 2 * dt
    qba = prm[_SBA] ** 2 * dt
    for i in range(3):
        P[3 + i, 3 + i] += qv
        P[6 + i, 6 + i] += qt
        P[9 + i, 9 + i] += qbg
        P[12 + i, 12 + i] += qba
    _symmetrize(P)


@nb.njit(**JIT)
def _inject(x, P, dx):
    """Add the error estimate to the nominal state and reset it (Solà §7.2, G = I - [dth/2]x)."""
    for i in range(6):
        x[i] += dx[i]
    for i in range(9, N_ERR):
        x[1 + i] += dx[i]
    dq = quat_exp(dx[6], dx[7], dx[8])
    q1 = quat_mul(x[6:10], dq)
    _normalize_into(q1, x)
    h0 = 0.5 * dx[6]
    h1 = 0.5 * dx[7]
    h2 = 0.5 * dx[8]
    # G = I - [h]x = [[1, h2, -h1], [-h2, 1, h0], [h1, -h0, 1]]
    for j in range(N_ERR):          # rows: P[6:9, :] = G P[6:9, :]
        a, b, c = P[6, j], P[7, j], P[8, j]
        P[6, j] = a + h2 * b - h1 * c
        P[7, j] = -h2 * a + b + h0 * c
        P[8, j] = h1 * a - h0 * b + c
    for i in range(N_ERR):          # columns: P[:, 6:9] = P[:, 6:9] G^T
        a, b, c = P[i, 6], P[i, 7], P[i, 8]
        P[i, 6] = a + h2 * b - h1 * c
        P[i, 7] = -h2 * a + b + h0 * c
        P[i, 8] = h1 * a - h0 * b + c
    _symmetrize(P)


@nb.njit(**JIT)
def _joseph_theta(P, U, K, Hth, rvar):
    """Joseph update for an m-row H that is non-zero only on the attitude block (``Hth``,
    m x 3), with ``U = P H^T`` (15 x m), gain ``K`` (15 x m) and ``R = rvar I``."""
    m = K.shape[1]
    N = np.empty((N_ERR, N_ERR))    # N = (I - K H) P = P - K U^T
    for i in range(N_ERR):
        for j in range(N_ERR):
            s = P[i, j]
            for k in range(m):
                s -= K[i, k] * U[j, k]
            N[i, j] = s
    NH = np.empty((N_ERR, m))       # N H^T
    for i in range(N_ERR):
        for k in range(m):
            NH[i, k] = N[i, 6] * Hth[k, 0] + N[i, 7] * Hth[k, 1] + N[i, 8] * Hth[k, 2]
    for i in range(N_ERR):          # P = N - N H^T K^T + K R K^T
        for j in range(N_ERR):
            s = N[i, j]
            for k in range(m):
                s += (rvar * K[i, k] - NH[i, k]) * K[j, k]
            P[i, j] = s


@nb.njit(**JIT)
def _mag_update(x, P, mag, prm):
    r = quat_to_rot_nb(x[6:10])
    if prm[_MODE] == 0.0:
        # 3-axis: h = R^T m_ned, H_theta = [h]x
        h = np.empty(3)
        for i in range(3):
            h[i] = r[0, i] * prm[_MNED] + r[1, i] * prm[_MNED + 1] + r[2, i] * prm[_MNED + 2]
        Hth = np.zeros((3, 3))
        Hth[0, 1] = -h[2]
        Hth[0, 2] = h[1]
        Hth[1, 0] = h[2]
        Hth[1, 2] = -h[0]
        Hth[2, 0] = -h[1]
        Hth[2, 1] = h[0]
        rvar = prm[_RMAG]
        U = np.empty((N_ERR, 3))
        for i in range(N_ERR):
            for k in range(3):
                U[i, k] = P[i, 6] * Hth[k, 0] + P[i, 7] * Hth[k, 1] + P[i, 8] * Hth[k, 2]
        S = np.empty((3, 3))
        for a in range(3):
            for b in range(3):
                S[a, b] = Hth[a, 0] * U[6, b] + Hth[a, 1] * U[7, b] + Hth[a, 2] * U[8, b]
            S[a, a] += rvar
        # inverse of the symmetric 3x3 S (adjugate)
        c00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
        c01 = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
        c02 = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
        det = S[0, 0] * c00 + S[0, 1] * c01 + S[0, 2] * c02
        Si = np.empty((3, 3))
        Si[0, 0] = c00 / det
        Si[1, 0] = c01 / det
        Si[2, 0] = c02 / det
        Si[0, 1] = (S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]) / det
        Si[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) / det
        Si[2, 1] = (S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]) / det
        Si[0, 2] = (S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]) / det
        Si[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) / det
        Si[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) / det
        y0 = mag[0] - h[0]
        y1 = mag[1] - h[1]
        y2 = mag[2] - h[2]
        K = np.empty((N_ERR, 3))
        dx = np.empty(N_ERR)
        for i in range(N_ERR):
            for k in range(3):
                K[i, k] = U[i, 0] * Si[0, k] + U[i, 1] * Si[1, k] + U[i, 2] * Si[2, k]
            dx[i] = K[i, 0] * y0 + K[i, 1] * y1 + K[i, 2] * y2
        _joseph_theta(P, U, K, Hth, rvar)
    else:
        # heading: z = decl - atan2(m_w,e, m_w,n) with m_w = R_hat m, H = e3^T R_hat
        mn = r[0, 0] * mag[0] + r[0, 1] * mag[1] + r[0, 2] * mag[2]
        me = r[1, 0] * mag[0] + r[1, 1] * mag[1] + r[1, 2] * mag[2]
        if math.sqrt(mn * mn + me * me) < 0.2 * prm[_MH]:
            return
        z = prm[_DECL] - math.atan2(me, mn)
        z = (z + math.pi) % (2.0 * math.pi) - math.pi
        Hth = np.empty((1, 3))
        for k in range(3):
            Hth[0, k] = r[2, k]
        rvar = prm[_RHEAD]
        U = np.empty((N_ERR, 1))
        for i in range(N_ERR):
            U[i, 0] = P[i, 6] * Hth[0, 0] + P[i, 7] * Hth[0, 1] + P[i, 8] * Hth[0, 2]
        s = Hth[0, 0] * U[6, 0] + Hth[0, 1] * U[7, 0] + Hth[0, 2] * U[8, 0] + rvar
        K = np.empty((N_ERR, 1))
        dx = np.empty(N_ERR)
        for i in range(N_ERR):
            K[i, 0] = U[i, 0] / s
            dx[i] = K[i, 0] * z
        _joseph_theta(P, U, K, Hth, rvar)
    _inject(x, P, dx)


@nb.njit(**JIT)
def _pos_update(x, P, pos, vel, prm):
    """Position + velocity update, H = [I_6 0], Joseph form, R = diag(prm[_RPOS:_RPOS+6])."""
    y = np.empty(6)
    for i in range(3):
        y[i] = pos[i] - x[i]
        y[3 + i] = vel[i] - x[3 + i]
    # Cholesky S = P[:6, :6] + R = L L^T
    L = np.zeros((6, 6))
    for i in range(6):
        for j in range(i + 1):
            s = P[i, j]
            if i == j:
                s += prm[_RPOS + i]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    # K^T = S^-1 P[:6, :]  (6 x 15), by forward and back substitution
    Kt = np.empty((6, N_ERR))
    for c in range(N_ERR):
        for i in range(6):
            s = P[i, c]
            for k in range(i):
                s -= L[i, k] * Kt[k, c]
            Kt[i, c] = s / L[i, i]
        for i in range(5, -1, -1):
            s = Kt[i, c]
            for k in range(i + 1, 6):
                s -= L[k, i] * Kt[k, c]
            Kt[i, c] = s / L[i, i]
    dx = np.empty(N_ERR)
    for c in range(N_ERR):
        s = 0.0
        for k in range(6):
            s += Kt[k, c] * y[k]
        dx[c] = s
    N = np.empty((N_ERR, N_ERR))    # N = (I - K H) P = P - K P[:6, :]
    for i in range(N_ERR):
        for j in range(N_ERR):
            s = P[i, j]
            for k in range(6):
                s -= Kt[k, i] * P[k, j]
            N[i, j] = s
    for i in range(N_ERR):          # P = N - N[:, :6] K^T + K R K^T
        for j in range(N_ERR):
            s = N[i, j]
            for k in range(6):
                s += (prm[_RPOS + k] * Kt[k, i] - N[i, k]) * Kt[k, j]
            P[i, j] = s
    _inject(x, P, dx)


@nb.njit(**JIT)
def _output(x, last, out, g):
    """out = [p, v, q, w - b_g, R (f - b_a) + g e3] (16) for :meth:`Estimator.state`."""
    r = quat_to_rot_nb(x[6:10])
    for i in range(10):
        out[i] = x[i]
    for i in range(3):
        out[10 + i] = last[3 + i] - x[10 + i]
    for i in range(3):
        out[13 + i] = (r[i, 0] * (last[0] - x[13]) + r[i, 1] * (last[1] - x[14])
                       + r[i, 2] * (last[2] - x[15]))
    out[15] += g


@nb.njit(**JIT)
def _finite3(v):
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


@nb.njit(**JIT)
def _step(x, P, last, out, f, w, mag, dt, has_pos, pos, vel, prm):
    """One filter step; returns 0, or an error code with nothing changed."""
    if not (_finite3(f) and _finite3(w) and _finite3(mag)):
        return _ERR_NONFINITE
    if has_pos and not (_finite3(pos) and _finite3(vel)):
        return _ERR_NONFINITE
    _propagate(x, P, last, f, w, dt, prm)
    _mag_update(x, P, mag, prm)
    if has_pos:
        _pos_update(x, P, pos, vel, prm)
    _output(x, last, out, prm[_G])
    return 0


# -- the filter -----------------------------------------------------------------------------

def _pack(config: EstimatorConfig, gravity: float) -> np.ndarray:
    prm = np.zeros(_NPRM)
    m = np.asarray(config.mag_ned, dtype=float)
    mh = math.hypot(m[0], m[1])
    prm[_G] = gravity
    prm[_SG] = config.gyro_std
    prm[_SA] = config.accel_std
    prm[_SBG] = config.gyro_bias_walk
    prm[_SBA] = config.accel_bias_walk
    prm[_RMAG] = config.mag_std ** 2
    prm[_RHEAD] = (config.mag_std / mh) ** 2
    prm[_DECL] = math.atan2(m[1], m[0])
    prm[_MH] = mh
    prm[_MODE] = _MODES[config.mag_fusion]
    prm[_MNED:_MNED + 3] = m
    prm[_RPOS:_RPOS + 3] = np.asarray(config.position_std, dtype=float) ** 2
    prm[_RPOS + 3:_RPOS + 6] = np.asarray(config.velocity_std, dtype=float) ** 2
    return prm


class Estimator:
    """15-state error-state EKF (see the module docstring for the model and the choices).

    Feed every IMU sample, with the position sample when one arrives at that time::

        est.update(ImuSample(t, accel, gyro, mag), pos)   # pos: PositionSample or None
        s = est.state()                                    # VehicleState at t
    """

    def __init__(self, config: EstimatorConfig = EstimatorConfig(), gravity: float = 9.81):
        if not isinstance(config, EstimatorConfig):
            raise TypeError("config must be an EstimatorConfig")
        if not (math.isfinite(gravity) and gravity > 0.0):
            raise ValueError(f"gravity must be finite and > 0, got {gravity!r}")
        self.config = config
        self.gravity = float(gravity)
        self._prm = _pack(config, self.gravity)
        self._max_dt = config.max_dt
        self._tol = config.pos_time_tolerance
        self._dummy = np.zeros(3)
        self.reset()

    def reset(self) -> None:
        """Back to uninitialized (the next IMU sample is again the first)."""
        self._x = np.zeros(N_NOM)
        self._x[6] = 1.0
        self._P = np.zeros((N_ERR, N_ERR))
        self._last = np.zeros(6)          # last accel (3), gyro (3)
        self._out = np.zeros(N_NOM)
        self._t: float | None = None
        self._initialized = False
        self._acc_sum = np.zeros(3)
        self._mag_sum = np.zeros(3)
        self._n_sum = 0

    @property
    def initialized(self) -> bool:
        return self._initialized

    def update(self, imu: ImuSample, pos: PositionSample | None = None) -> None:
        """One step at ``imu.t``: propagate with the IMU, fuse the magnetometer, then ``pos``.

        Raises :class:`RejectedSample`, leaving the filter unchanged, on non-finite input, on an
        IMU interval ``dt`` <= 0 (or > ``max_dt`` once initialized), on a position sample whose
        time differs from ``imu.t`` by more than ``pos_time_tolerance``, or when the first samples
        give no direction to initialize from; anything else it raises is a bug.
        """
        if pos is None:
            self.update_arrays(imu.t, imu.accel, imu.gyro, imu.mag)
        else:
            self.update_arrays(imu.t, imu.accel, imu.gyro, imu.mag, pos.position, pos.velocity, pos.t)

    def update_arrays(self, t: float, accel: np.ndarray, gyro: np.ndarray, mag: np.ndarray,
                      position: np.ndarray | None = None, velocity: np.ndarray | None = None,
                      position_t: float | None = None) -> None:
        """:meth:`update` on plain arrays (the SITL's per-sample path: no sample objects built):
        ``accel``, ``gyro``, ``mag`` and ``position``, ``velocity`` as the fields of
        :class:`ImuSample` and :class:`PositionSample` (float64 3-vectors, C-contiguous and
        writeable: views into one buffer do), ``position_t`` the position sample's time
        (default ``t``). The same checks and errors."""
        has_pos = position is not None
        if not self._initialized:
            self._update_uninitialized(t, accel, gyro, mag, position, velocity, t if position_t is None else position_t)
            return
        dt = t - self._t
        if not (0.0 < dt <= self._max_dt):
            raise RejectedSample(f"IMU interval dt = {dt!r} s (t = {t!r} after {self._t!r}) must be "
                             f"finite, > 0 and <= max_dt = {self._max_dt} s")
        if not has_pos:
            code = _step(self._x, self._P, self._last, self._out, accel, gyro, mag,
                         dt, False, self._dummy, self._dummy, self._prm)
        else:
            if position_t is not None and not abs(position_t - t) <= self._tol:
                raise RejectedSample(f"position sample at t = {position_t!r} s does not match the IMU "
                                 f"sample at t = {t!r} s (tolerance {self._tol} s)")
            code = _step(self._x, self._P, self._last, self._out, accel, gyro, mag,
                         dt, True, position, velocity, self._prm)
        if code:
            raise RejectedSample(f"non-finite IMU or position sample at t = {t!r} s (ignored)")
        self._t = t

    def _update_uninitialized(self, t: float, accel, gyro, mag, position, velocity, position_t: float) -> None:
        has_pos = position is not None
        vecs = [accel, gyro, mag] + ([position, velocity] if has_pos else [])
        if not (math.isfinite(t) and all(np.all(np.isfinite(v)) for v in vecs)
                and (not has_pos or math.isfinite(position_t))):
            raise RejectedSample(f"non-finite IMU or position sample at t = {t!r} s (ignored)")
        if self._t is not None and not t > self._t:
            raise RejectedSample(f"IMU interval dt = {t - self._t!r} s (t = {t!r} after "
                             f"{self._t!r}) must be > 0")
        if has_pos and not abs(position_t - t) <= self._tol:
            raise RejectedSample(f"position sample at t = {position_t!r} s does not match the IMU "
                             f"sample at t = {t!r} s (tolerance {self._tol} s)")
        self._acc_sum += accel
        self._mag_sum += mag
        self._n_sum += 1
        if not has_pos or self._n_sum < self.config.init_samples:
            self._t = t
            return
        q = self._triad(self._acc_sum / self._n_sum, self._mag_sum / self._n_sum)
        if q is None:
            self._acc_sum[:] = 0.0
            self._mag_sum[:] = 0.0
            self._n_sum = 0
            raise RejectedSample(f"cannot initialize at t = {t!r} s: the accelerometer or the "
                             "tilt-compensated magnetometer has no usable direction")
        self._x[0:3] = position
        self._x[3:6] = velocity
        self._x[6:10] = q
        self._x[10:16] = 0.0
        c = self.config
        r = quat_to_rot(q)
        att_w = np.diag([c.init_tilt_std ** 2, c.init_tilt_std ** 2, c.init_yaw_std ** 2])
        P = np.zeros((N_ERR, N_ERR))
        P[0:3, 0:3] = np.eye(3) * c.init_position_std ** 2
        P[3:6, 3:6] = np.eye(3) * c.init_velocity_std ** 2
        P[6:9, 6:9] = r.T @ att_w @ r     # world roll/pitch/yaw prior in the body error frame
        P[9:12, 9:12] = np.eye(3) * c.init_gyro_bias_std ** 2
        P[12:15, 12:15] = np.eye(3) * c.init_accel_bias_std ** 2
        self._P = 0.5 * (P + P.T)
        self._last[0:3] = accel
        self._last[3:6] = gyro
        _output(self._x, self._last, self._out, self.gravity)
        self._t = t
        self._initialized = True

    def _triad(self, f: np.ndarray, mag: np.ndarray) -> np.ndarray | None:
        """Roll/pitch from ``f = -g R^T e3``, yaw from the tilt-compensated field (TRIAD-like)."""
        if math.sqrt(f @ f) < 0.1 * self.gravity:
            return None
        roll = math.atan2(-f[1], -f[2])
        pitch = math.atan2(f[0], math.hypot(f[1], f[2]))
        # level the field with roll and pitch only: m_l = Ry(pitch) Rx(roll) m = Rz(yaw)^T m_ned
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        my = cr * mag[1] - sr * mag[2]
        mz = sr * mag[1] + cr * mag[2]
        mx = cp * mag[0] + sp * mz
        if math.hypot(mx, my) < 0.2 * self._prm[_MH]:
            return None
        yaw = self._prm[_DECL] - math.atan2(my, mx)
        return euler_to_quat(roll, pitch, yaw)

    def state(self) -> VehicleState:
        """The estimate at the last IMU time: angular velocity = gyro - b_g (body FRD),
        acceleration = R (f - b_a) + g e3 (world NED), both from the last IMU sample."""
        if not self._initialized:
            raise RuntimeError("Estimator.state(): not initialized yet (needs a first update "
                               "with both an IMU and a position sample)")
        o = self._out.copy()
        return VehicleState.of_arrays(self._t, o[0:3], o[3:6], o[6:10], o[10:13], o[13:16])

    def covariance_diagonal(self) -> np.ndarray:
        """Variances of (dp, dv, dtheta, db_g, db_a), 15 values (diagnostics)."""
        return np.diag(self._P).copy()

    @property
    def gyro_bias(self) -> np.ndarray:
        """rad/s, body FRD."""
        return self._x[10:13].copy()

    @property
    def accel_bias(self) -> np.ndarray:
        """m/s^2, body FRD."""
        return self._x[13:16].copy()
