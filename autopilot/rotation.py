"""Rotation helpers (numpy, pure): quaternions (w, x, y, z), rotation matrices, hat/vee.

Conventions: a quaternion or matrix maps body FRD vectors into world NED (``v_ned = R v_frd``);
Euler angles are the thesis' Z-Y-X sequence, ``R = Rz(psi) Ry(theta) Rx(phi)`` = ``W_R_B`` of
(1.10)-(1.12). This module is plain mathematics with no flight-stack state, and the physics
may use it too. It is the project's only home of rotation maths (``tests/test_architecture.py``).

Three kinds of function:

- compiled kernels (``numba.njit``) for other kernels and hot paths: :func:`cross`,
  :func:`quat_to_rot_nb`, :func:`quat_mul`, :func:`quat_exp`, :func:`hat`, :func:`vee`,
  :func:`rotvec_to_rot_nb`, the 3x3 products :func:`mat3_mul` and :func:`mat3_vec`, and
  ``euler_to_quat_nb``, ``rot_to_euler_nb`` (compiled twins of the numpy functions);
- per-sample numpy functions: :func:`quat_to_rot`, :func:`rot_to_quat`, :func:`euler_to_rot`,
  :func:`euler_to_quat`, :func:`rot_to_euler`, :func:`rotation_angle`, :func:`rotvec_to_rot`,
  :func:`yaw_only`;
- batch functions over leading axes (telemetry, metrics, plots): :func:`quats_to_rots`,
  :func:`quats_to_euler`, :func:`euler_to_quats`, :func:`quat_angle`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

#: the project's options for every compiled kernel (``nb.njit(**JIT)``): cached on disk, and
#: numpy's error model: a float division by zero gives inf or nan as the IEEE arithmetic does
#: instead of a per-division check that raises ZeroDivisionError, the same results bit for bit
#: otherwise, and the checks were most of a small kernel's time (the physics' 10 RK4 steps 1.7x
#: faster, ``bench/physics.py``). A kernel that must refuse a zero divisor tests it itself.
JIT = dict(cache=True, error_model="numpy")


@nb.njit(**JIT)
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (compiled: on small arrays ``np.cross``'s per-call overhead is the cost)."""
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@nb.njit(**JIT)
def quat_to_rot_nb(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of the unit quaternion (w, x, y, z) (compiled; ``q`` float64)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    r = np.empty((3, 3))
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y - w * z)
    r[0, 2] = 2 * (x * z + w * y)
    r[1, 0] = 2 * (x * y + w * z)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z - w * x)
    r[2, 0] = 2 * (x * z - w * y)
    r[2, 1] = 2 * (y * z + w * x)
    r[2, 2] = 1 - 2 * (x * x + y * y)
    return r


@nb.njit(**JIT)
def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a (x) b`` of quaternions (w, x, y, z) (compiled)."""
    out = np.empty(4)
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return out


@nb.njit(**JIT)
def quat_exp(v0: float, v1: float, v2: float) -> np.ndarray:
    """Unit quaternion of the rotation vector (v0, v1, v2) (compiled; the exponential map)."""
    out = np.empty(4)
    ang = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if ang < 1e-9:
        s = 0.5
        out[0] = 1.0
    else:
        s = math.sin(0.5 * ang) / ang
        out[0] = math.cos(0.5 * ang)
    out[1] = s * v0
    out[2] = s * v1
    out[3] = s * v2
    return out


@nb.njit(**JIT)
def hat(a: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix of a 3-vector, thesis (1.16): ``hat(a) @ b == a x b``."""
    m = np.zeros((3, 3))
    m[0, 1] = -a[2]
    m[0, 2] = a[1]
    m[1, 0] = a[2]
    m[1, 2] = -a[0]
    m[2, 0] = -a[1]
    m[2, 1] = a[0]
    return m


@nb.njit(**JIT)
def mat3_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` of 3x3 matrices in plain loops (compiled): a kernel's ``@`` calls BLAS, whose
    call costs more than the product, and whose summation order differs in the last bit."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
    return out


@nb.njit(**JIT)
def mat3_vec(a: np.ndarray, v: np.ndarray, transpose: bool = False) -> np.ndarray:
    """``a @ v`` (or ``a.T @ v``) of a 3x3 matrix and a 3-vector in plain loops (compiled; see
    :func:`mat3_mul`)."""
    out = np.empty(3)
    for i in range(3):
        if transpose:
            out[i] = a[0, i] * v[0] + a[1, i] * v[1] + a[2, i] * v[2]
        else:
            out[i] = a[i, 0] * v[0] + a[i, 1] * v[1] + a[i, 2] * v[2]
    return out


@nb.njit(**JIT)
def vee(m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat` (takes the skew part of ``m``)."""
    out = np.empty(3)
    out[0] = 0.5 * (m[2, 1] - m[1, 2])
    out[1] = 0.5 * (m[0, 2] - m[2, 0])
    out[2] = 0.5 * (m[1, 0] - m[0, 1])
    return out


@nb.njit(**JIT)
def rotvec_to_rot_nb(w: np.ndarray) -> np.ndarray:
    """``exp(hat(w))`` (compiled; Rodrigues' formula, :func:`rotvec_to_rot` for kernels)."""
    th = np.sqrt(w @ w)
    k = hat(w)
    if th < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(th) / th * k + (1.0 - np.cos(th)) / th ** 2 * (k @ k)


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of the unit quaternion (w, x, y, z)."""
    return quat_to_rot_nb(np.ascontiguousarray(q, dtype=np.float64))


def rot_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = np.array([(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s])
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = np.array([(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = np.array([(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def euler_to_rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``W_R_B = Rz(yaw) Ry(pitch) Rx(roll)``, the transpose of the thesis' (1.11)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ])


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def rot_to_euler(r: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of ``R = Rz Ry Rx`` (pitch in [-pi/2, pi/2])."""
    pitch = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    return np.array([math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])])


#: compiled twins of :func:`euler_to_quat` and :func:`rot_to_euler` (the same source, for kernels)
euler_to_quat_nb = nb.njit(**JIT)(euler_to_quat)
rot_to_euler_nb = nb.njit(**JIT)(rot_to_euler)


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """Angle (rad) of the rotation ``r_a^T r_b``: the attitude error between two attitudes."""
    c = 0.5 * (np.trace(r_a.T @ r_b) - 1.0)
    return math.acos(max(-1.0, min(1.0, c)))


def rotvec_to_rot(v: np.ndarray) -> np.ndarray:
    """``exp(hat(v))``: the rotation by ``|v|`` rad about ``v`` (Rodrigues' formula)."""
    v = np.asarray(v, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]) / angle
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def yaw_only(r: np.ndarray) -> np.ndarray:
    """The level attitude with the heading (Z-Y-X yaw) of ``r``."""
    return euler_to_rot(0.0, 0.0, float(rot_to_euler(r)[2]))


# -- batch forms (leading axes ...) -----------------------------------------------------------

def quats_to_rots(q) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) ``w, x, y, z``."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def quats_to_euler(q) -> np.ndarray:
    """Z-Y-X Euler angles (roll, pitch, yaw) rad, (..., 3), of unit quaternions (..., 4)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def euler_to_quats(roll, pitch, yaw) -> np.ndarray:
    """Quaternions (..., 4) ``w, x, y, z`` of ``Rz(yaw) Ry(pitch) Rx(roll)`` (array arguments)."""
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def quat_angle(q_a, q_b) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) of ``R_a^T R_b`` from quaternions (..., 4): the
    attitude error, computed as ``2 atan2(|vec(q_a^* q_b)|, |w|)`` (exact near 0, unlike acos)."""
    qa = np.asarray(q_a, dtype=float)
    qb = np.asarray(q_b, dtype=float)
    w = np.sum(qa * qb, axis=-1)                                      # scalar part of q_a^* q_b
    v = (qa[..., :1] * qb[..., 1:] - qb[..., :1] * qa[..., 1:]
         - np.cross(qa[..., 1:], qb[..., 1:]))                        # vector part
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))
