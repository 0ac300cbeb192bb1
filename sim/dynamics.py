"""Nonlinear multirotor physics, pure: ``xdot = f(t, x, u, p)`` and a fixed-step RK4.

Equations (state and input layouts in ``sim.model``):

- translation in the world frame, thesis (1.43) (the world-frame form of (1.38)) / paper (4), (6)-(7):
  ``m pddot = m g e3 + R F_prop + F_ext`` (NED, gravity along +z);
- rotation, thesis (1.45)/(1.52) / paper (5), (8) with the gyroscopic term kept:
  ``J wdot = M - w x J w``, ``M = sum(p_i x F_i + s_i Kq_i Omega_i^2 t_i) + D w - Gamma_G + tau_ext``
  where ``F_i = Kt_i Omega_i^2 t_i`` (1.50), the drag reaction is (1.51) (paper Gamma_D), D is
  the rate damping (1.49) added to the propeller moments as (1.48) intends, and
  ``Gamma_G = sum I_R,i (w x W_i)`` with the spin vector ``W_i = -s_i Omega_i t_i`` (paper
  Gamma_G), plus the reaction ``-d/dt(I_R W_i)`` to spin acceleration and to the tilt rate
  turning the spin axis (the propeller groups' I_P w_P terms of thesis (1.44)-(1.45), with the
  rotor's inertia about its spin axis only). ``gyroscopic`` switches the first, ``rotor_reaction``
  the second; with both on, the total angular momentum R (J w + sum h_i) is conserved when no
  external torque acts. The reaction is off in the shipped airframes: with the assumed
  propeller inertias it couples every tilt rate into a large roll/pitch torque (holding the
  thrust level while the body pitches by theta needs tilts of about 2 theta), a stress case;
- each rotor's thrust direction through its current tilt, ``t_i = cos(a) t0 + sin(a) e``,
  thesis (1.32)-(1.33), paper (2);
- attitude: ``qdot = q (x) (0, w) / 2``, renormalised after every step (never Euler angles);
- motors: ``Omega_dot = (Omega_ss - Omega) / tau``, ``Omega_ss = m_hat clip(Th%) + q_hat`` when
  armed, 0 when disarmed, thesis (1.1)-(1.2);
- servos: ``xs_dot = A xs + B clip(alpha_ref)``, ``alpha = clip(C xs)`` (mechanical stops),
  thesis (1.3) with Table 1.1;
- flat ground at z = 0: while the vehicle touches it (z >= 0, not moving up) and the net force
  pushes it down, the ground holds it (no motion: normal force and friction); after each step a
  state below the ground is put back on it with its velocity removed (an inelastic touchdown).
  A disarmed vehicle therefore rests at z = 0 without sinking or bouncing; take-off lifts off.
  The contact acts at the CG with unlimited friction and no levelling torque (no landing-gear
  model): a vehicle that touches down tilted rests tilted, does not slide under a side force,
  and stays held until its thrust's vertical component exceeds its weight.

Aerodynamics beyond the thesis' and the paper's model (off unless the airframe file has an
``[aero]`` or a ``[rotors.aero]`` table, ``params.airframe``; then the kernel skips none of the
above and adds), written as RotorPy's ``Multirotor.compute_body_wrench`` writes them so that a
calibrated RotorPy parameter set moves over, each rotor's terms along its *tilted* thrust axis t
where RotorPy has the body z: with the body airspeed ``v_b = R^T (v - wind)`` (the wind from the
input vector, ``sim.model``) and each hub's local airspeed ``l_i = v_b + w x p_i`` split into its
axial part ``(l_i . t_i) t_i`` and in-plane part ``l_p``:

- parasitic drag at the CG, ``-|v_b| diag(c_Dx, c_Dy, c_Dz) v_b`` (N; c_D in N s^2/m^2);
- rotor drag (the H-force), ``-Omega_i k_d l_p`` (k_d in kg/rad: N per rad/s per m/s);
- induced inflow, ``-Omega_i k_z (l_i . t_i) t_i`` (k_z in kg/rad: the thrust lost climbing);
- translational lift, ``k_h |l_p|^2 t_i`` (k_h in kg/m), while the rotor turns;
- blade flapping, the moment ``-k_flap Omega_i (l_i x t_i)`` (k_flap in kg m/rad; RotorPy's sign:
  positive pitches the nose down in forward flight);
- ground effect (``ground_effect = true``, Cheeseman and Bennett 1955), the thrust times
  ``1 / (1 - (r / 4h)^2)`` at hub height h (held at r/2 and above, a ratio of at most 4/3).

The hub forces act at p_i (their moments about the CG are added); a fault's effectiveness scales
a rotor's terms as it scales its thrust. With these terms the wind is felt through them and the
world adds no drag of its own (``sim.world``).

The kernels are compiled with numba: a step is on the hot path of the SITL, where a Python/numpy
RK4 would cost many times the step's budget (``BENCHMARKS.md``).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from autopilot.rotation import JIT
from sim.model import (BASE, R_AXIS, R_EFF, R_FAIL, R_IPROP, R_KD, R_KFLAP, R_KH, R_KQ, R_KT, R_KZ, R_LAT,
                       R_OFF, R_OFFSET, R_POS, R_RADIUS, R_SLOPE, R_SPIN, R_STUCK, R_TAU, R_THR_MAX, R_THR_MIN,
                       R_TILT, S_AERO, S_CD, S_DAMP, S_G, S_GE, S_GYRO, S_MASS, S_REACT, S_NR, S_NT,
                       S_SERVO_OFF, SV_HOLD, SV_MAX, SV_MIN, SV_N, SV_OFF, SV_RATE, PlantParams)

_JIT = dict(JIT, nogil=True)


@nb.njit(**_JIT)
def _deriv(x, u, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, out, contact, servo):
    """Write xdot into ``out``; returns the world-frame acceleration's z component before contact.
    ``servo``: scratch of shape (2, max(n_tilts, 1)), the servo angles and rates (no allocation
    on the per-step path)."""
    n_r = int(scal[S_NR])
    n_t = int(scal[S_NT])
    mass = scal[S_MASS]
    g = scal[S_G]
    gyro = scal[S_GYRO] != 0.0
    react = scal[S_REACT] != 0.0
    soff = int(scal[S_SERVO_OFF])
    armed = u[n_r + n_t] > 0.5

    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    # body -> world rotation
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)

    fx = 0.0
    fy = 0.0
    fz = 0.0
    e = n_r + n_t + 1
    aero = scal[S_AERO] != 0.0
    ground_effect = scal[S_GE] != 0.0
    vbx = 0.0
    vby = 0.0
    vbz = 0.0
    if aero:
        # the body's airspeed (body FRD): R^T (v - wind)
        vax = x[3] - u[e + 6]
        vay = x[4] - u[e + 7]
        vaz = x[5] - u[e + 8]
        vbx = r00 * vax + r10 * vay + r20 * vaz
        vby = r01 * vax + r11 * vay + r21 * vaz
        vbz = r02 * vax + r12 * vay + r22 * vaz
        speed = np.sqrt(vbx * vbx + vby * vby + vbz * vbz)
        # parasitic drag at the CG, -|v| diag(c_D) v (RotorPy's D)
        fx -= speed * scal[S_CD] * vbx
        fy -= speed * scal[S_CD + 1] * vby
        fz -= speed * scal[S_CD + 2] * vbz
    mx = scal[S_DAMP] * wx
    my = scal[S_DAMP + 1] * wy
    mz = scal[S_DAMP + 2] * wz
    # servos (1.3): state derivative, output angle alpha (mechanical stops) and its rate
    alphas = servo[0]
    alpha_rates = servo[1]
    for j in range(n_t):
        off = soff + int(smeta[j, SV_OFF])
        n = int(smeta[j, SV_N])
        ref = u[n_r + j]
        if ref < smeta[j, SV_MIN]:
            ref = smeta[j, SV_MIN]
        elif ref > smeta[j, SV_MAX]:
            ref = smeta[j, SV_MAX]
        alpha = 0.0
        rate = 0.0
        hold = smeta[j, SV_HOLD] != 0.0
        for k in range(n):
            acc = 0.0
            if not hold:                  # a frozen servo (sim.faults): its states stand still
                acc = sb[j, k] * ref
                for m in range(n):
                    acc += sa[j, k, m] * x[off + m]
            out[off + k] = acc
            alpha += sc[j, k] * x[off + k]
            rate += sc[j, k] * acc
        if abs(rate) > smeta[j, SV_RATE]:
            # a slew-limited servo (sim.faults): its state moves along the same direction, slower
            scale = smeta[j, SV_RATE] / abs(rate)
            for k in range(n):
                out[off + k] *= scale
            rate *= scale
        if alpha <= smeta[j, SV_MIN]:
            alpha = smeta[j, SV_MIN]
            rate = 0.0
        elif alpha >= smeta[j, SV_MAX]:
            alpha = smeta[j, SV_MAX]
            rate = 0.0
        alphas[j] = alpha
        alpha_rates[j] = rate

    hx = 0.0
    hy = 0.0
    hz = 0.0
    for i in range(n_r):
        om = x[BASE + i]
        # motor lag (1.1)-(1.2)
        if armed:
            th = u[i]
            if th < rot[i, R_THR_MIN]:
                th = rot[i, R_THR_MIN]
            elif th > rot[i, R_THR_MAX]:
                th = rot[i, R_THR_MAX]
            target = rot[i, R_SLOPE] * th + rot[i, R_OFFSET]
        else:
            target = 0.0
        fail = rot[i, R_FAIL]
        if fail == R_OFF:
            target = 0.0                  # a stopped motor (sim.faults) spins down
        om_dot = 0.0 if fail == R_STUCK else (target - om) / rot[i, R_TAU]
        out[BASE + i] = om_dot
        j = int(rot[i, R_TILT])
        tx = rot[i, R_AXIS]
        ty = rot[i, R_AXIS + 1]
        tz = rot[i, R_AXIS + 2]
        tdx = 0.0
        tdy = 0.0
        tdz = 0.0
        if j >= 0:
            ca = np.cos(alphas[j])
            sn = np.sin(alphas[j])
            ex = rot[i, R_LAT]
            ey = rot[i, R_LAT + 1]
            ez = rot[i, R_LAT + 2]
            ad = alpha_rates[j]
            tdx = ad * (ca * ex - sn * tx)
            tdy = ad * (ca * ey - sn * ty)
            tdz = ad * (ca * ez - sn * tz)
            tx = ca * tx + sn * ex
            ty = ca * ty + sn * ey
            tz = ca * tz + sn * ez
        om2 = om * abs(om)
        eff = rot[i, R_EFF]               # 1 when healthy: the products below are then exact
        f = rot[i, R_KT] * eff * om2
        px = rot[i, R_POS]
        py = rot[i, R_POS + 1]
        pz = rot[i, R_POS + 2]
        if ground_effect:
            f *= _ground_effect(x[2] + r20 * px + r21 * py + r22 * pz, rot[i, R_RADIUS])
        fx += f * tx
        fy += f * ty
        fz += f * tz
        dq = rot[i, R_SPIN] * rot[i, R_KQ] * eff * om2
        mx += py * f * tz - pz * f * ty + dq * tx
        my += pz * f * tx - px * f * tz + dq * ty
        mz += px * f * ty - py * f * tx + dq * tz
        if aero:
            ax_, ay_, az_, flx, fly, flz = _rotor_aero(rot, i, om * eff, tx, ty, tz, vbx + wy * pz - wz * py,
                                                       vby + wz * px - wx * pz, vbz + wx * py - wy * px)
            fx += ax_
            fy += ay_
            fz += az_
            mx += py * az_ - pz * ay_ + flx
            my += pz * ax_ - px * az_ + fly
            mz += px * ay_ - py * ax_ + flz
        # spin angular momentum h_i = -s I_R Omega t; the body feels -w x h (gyroscopic)
        # and -dh/dt (reaction to spin acceleration and to the tilt turning the spin axis)
        ir = -rot[i, R_SPIN] * rot[i, R_IPROP]
        if gyro:
            hx += ir * om * tx
            hy += ir * om * ty
            hz += ir * om * tz
        if react:
            mx -= ir * (om_dot * tx + om * tdx)
            my -= ir * (om_dot * ty + om * tdy)
            mz -= ir * (om_dot * tz + om * tdz)

    # external torque (body) and gyroscopic torque -w x h (paper Gamma_G)
    mx += u[e + 3] - (wy * hz - wz * hy)
    my += u[e + 4] - (wz * hx - wx * hz)
    mz += u[e + 5] - (wx * hy - wy * hx)
    # J wdot = M - w x J w
    jwx = inertia[0, 0] * wx + inertia[0, 1] * wy + inertia[0, 2] * wz
    jwy = inertia[1, 0] * wx + inertia[1, 1] * wy + inertia[1, 2] * wz
    jwz = inertia[2, 0] * wx + inertia[2, 1] * wy + inertia[2, 2] * wz
    tx = mx - (wy * jwz - wz * jwy)
    ty = my - (wz * jwx - wx * jwz)
    tz = mz - (wx * jwy - wy * jwx)
    ax = (r00 * fx + r01 * fy + r02 * fz + u[e]) / mass
    ay = (r10 * fx + r11 * fy + r12 * fz + u[e + 1]) / mass
    az = (r20 * fx + r21 * fy + r22 * fz + u[e + 2]) / mass + g

    if contact and x[2] >= 0.0 and x[5] >= 0.0 and az >= 0.0:
        # held by the ground: no motion of the rigid body (actuators still evolve)
        for k in range(BASE):
            out[k] = 0.0
        return az
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = ax
    out[4] = ay
    out[5] = az
    out[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[10] = inertia_inv[0, 0] * tx + inertia_inv[0, 1] * ty + inertia_inv[0, 2] * tz
    out[11] = inertia_inv[1, 0] * tx + inertia_inv[1, 1] * ty + inertia_inv[1, 2] * tz
    out[12] = inertia_inv[2, 0] * tx + inertia_inv[2, 1] * ty + inertia_inv[2, 2] * tz
    return az


@nb.njit(**_JIT)
def _rotor_aero(rot, i, om, tx, ty, tz, lx, ly, lz):
    """A rotor's aerodynamic force and moment beyond thrust, RotorPy's ``compute_body_wrench``
    terms with its thrust axis ``t`` (the tilted one) for RotorPy's body z: with ``l`` the local
    airspeed at the hub (body FRD, ``v_body + w x p``), ``l_a = (l . t)`` its axial part and ``l_p =
    l - l_a t`` the in-plane one, the force adds ``-om (k_d l_p + k_z l_a t)`` (rotor drag, the
    H-force, and the induced inflow) and ``k_h |l_p|^2 t`` (translational lift, while the rotor
    turns) to the thrust; the moment is ``-k_flap om (l x t)`` (blade flapping; the
    sign is RotorPy's: with k_flap > 0 it pitches the nose down in forward flight). ``om`` is the
    rotor speed times its effectiveness (a fault scales these terms as it scales the thrust).
    Returns the extra force (at the hub) and the flapping moment."""
    la = lx * tx + ly * ty + lz * tz
    ipx = lx - la * tx
    ipy = ly - la * ty
    ipz = lz - la * tz
    kd = rot[i, R_KD]
    kz = rot[i, R_KZ]
    lift = rot[i, R_KH] * (ipx * ipx + ipy * ipy + ipz * ipz) if om > 0.0 else 0.0
    fx = -om * (kd * ipx + kz * la * tx) + lift * tx
    fy = -om * (kd * ipy + kz * la * ty) + lift * ty
    fz = -om * (kd * ipz + kz * la * tz) + lift * tz
    kf = -rot[i, R_KFLAP] * om
    return fx, fy, fz, kf * (ly * tz - lz * ty), kf * (lz * tx - lx * tz), kf * (lx * ty - ly * tx)


@nb.njit(**_JIT)
def _ground_effect(z_ned, radius):
    """The thrust ratio in ground effect (Cheeseman and Bennett, 1955): ``1 / (1 - (R / 4h)^2)``
    at a hub height h = -z above the flat ground at z = 0, h held at R/2 and above (the formula
    is for h/R >= 0.5: the ratio is at most 4/3); 1 for a rotor of no radius."""
    if radius <= 0.0:
        return 1.0
    h = -z_ned
    if h < 0.5 * radius:
        h = 0.5 * radius
    q = radius / (4.0 * h)
    return 1.0 / (1.0 - q * q)


@nb.njit(**_JIT)
def _integrate(x, u, dt, n_steps, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, ground,
               record):
    """``n_steps`` RK4 steps (:func:`_steps`) from a copy of ``x``; returns the final state and
    the recorded states (every step's when ``record``, else none)."""
    hist = np.empty((n_steps if record else 0, x.shape[0]))
    x = x.copy()
    _steps(x, u, dt, n_steps, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, ground, hist, record)
    return x, hist


@nb.njit(**_JIT)
def unpack(blob):
    """The eight kernel arrays of ``PlantParams.blob`` as views (compiled): (scalars, rotor,
    inertia, inertia_inv, servo_a, servo_b, servo_c, servo_meta)."""
    o = 24
    shapes = np.empty((8, 3), dtype=np.int64)
    sizes = np.empty(8, dtype=np.int64)
    for k in range(8):
        n = 1
        for d in range(3):
            shapes[k, d] = int(blob[3 * k + d])
            n *= shapes[k, d]
        sizes[k] = n
    scal = blob[o:o + sizes[0]]
    o += sizes[0]
    rot = blob[o:o + sizes[1]].reshape((shapes[1, 0], shapes[1, 1]))
    o += sizes[1]
    inertia = blob[o:o + 9].reshape((3, 3))
    o += 9
    inertia_inv = blob[o:o + 9].reshape((3, 3))
    o += 9
    sa = blob[o:o + sizes[4]].reshape((shapes[4, 0], shapes[4, 1], shapes[4, 2]))
    o += sizes[4]
    sb = blob[o:o + sizes[5]].reshape((shapes[5, 0], shapes[5, 1]))
    o += sizes[5]
    sc = blob[o:o + sizes[6]].reshape((shapes[6, 0], shapes[6, 1]))
    o += sizes[6]
    smeta = blob[o:o + sizes[7]].reshape((shapes[7, 0], shapes[7, 1]))
    return scal, rot, inertia, inertia_inv, sa, sb, sc, smeta


@nb.njit(**_JIT)
def _advance(x, out, u, dt, n_steps, blob):
    """``n_steps`` RK4 steps with the ground from ``x`` into ``out`` (a new array of x's size):
    the world's per-sample call, on the plant's one array (``PlantParams.blob``), which returns
    nothing (a returned array costs its boxing)."""
    scal, rot, inertia, inertia_inv, sa, sb, sc, smeta = unpack(blob)
    for i in range(x.shape[0]):
        out[i] = x[i]
    _steps(out, u, dt, n_steps, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, True, np.empty((0, 0)), False)


@nb.njit(**_JIT)
def _steps(x, u, dt, n_steps, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, ground, hist, record):
    """``n_steps`` classical RK4 steps of ``x`` in place with u held (zero-order hold), the
    quaternion renormalised and the ground contact applied after each; records every state in
    ``hist`` when ``record``. One compiled loop with its scratch allocated once (a step per
    function call, or the stages in rows of one work array, measured 1.3-1.8x slower)."""
    n = x.shape[0]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    servo = np.empty((2, max(int(scal[S_NT]), 1)))
    for step in range(n_steps):
        _deriv(x, u, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, k1, ground, servo)
        for i in range(n):
            tmp[i] = x[i] + 0.5 * dt * k1[i]
        _deriv(tmp, u, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, k2, ground, servo)
        for i in range(n):
            tmp[i] = x[i] + 0.5 * dt * k2[i]
        _deriv(tmp, u, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, k3, ground, servo)
        for i in range(n):
            tmp[i] = x[i] + dt * k3[i]
        _deriv(tmp, u, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, k4, ground, servo)
        for i in range(n):
            x[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        qn = np.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        for i in range(6, 10):
            x[i] /= qn
        if ground and x[2] >= 0.0:
            # touchdown (inelastic) or resting: put back on the ground; held if pushed into it
            x[2] = 0.0
            if x[5] > 0.0:
                x[5] = 0.0
            az = _deriv(x, u, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, tmp, False, servo)
            if az >= 0.0:
                for i in range(3, 6):
                    x[i] = 0.0
                for i in range(10, 13):
                    x[i] = 0.0
        if record:
            hist[step] = x


#: the compiled state derivative, for other compiled kernels (``sim.sensors``' one-pass sample):
#: ``deriv_nb(x, u, scal, rot, inertia, inertia_inv, sa, sb, sc, smeta, out, contact, servo)``
#: (``servo``: a (2, max(n_tilts, 1)) scratch array)
deriv_nb = _deriv


def _checked(x, u, p: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Float64, contiguous state and input of the airframe's sizes (ValueError otherwise)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    u = np.ascontiguousarray(u, dtype=np.float64)
    if x.shape != (p.n_state,) or u.shape != (p.n_input,):
        raise ValueError(f"airframe {p.airframe.name!r} needs a state of {p.n_state} and an input of "
                         f"{p.n_input} numbers, got shapes {x.shape} and {u.shape}")
    return x, u


def f(t: float, x: np.ndarray, u: np.ndarray, p: PlantParams, ground: bool = True) -> np.ndarray:
    """State derivative ``xdot = f(t, x, u, p)`` (time-invariant: ``t`` is accepted, unused)."""
    x, u = _checked(x, u, p)
    out = np.empty(x.shape)
    _deriv(x, u, p.scalars,
           p.rotor, p.inertia, p.inertia_inv, p.servo_a, p.servo_b, p.servo_c, p.servo_meta, out,
           ground, np.empty((2, max(p.n_tilts, 1))))
    return out


def rk4_step(x: np.ndarray, u: np.ndarray, dt: float, p: PlantParams, ground: bool = True) -> np.ndarray:
    """One classical RK4 step of length ``dt`` (s) with ``u`` held; returns the new state."""
    x, u = _checked(x, u, p)
    return _integrate(x, u, float(dt), 1, p.scalars, p.rotor, p.inertia, p.inertia_inv, p.servo_a, p.servo_b,
                      p.servo_c, p.servo_meta, ground, False)[0]


def advance(x: np.ndarray, u: np.ndarray, dt: float, n_steps: int, p: PlantParams) -> np.ndarray:
    """:func:`integrate` with the ground and without a record, for a caller that owns well-formed
    arrays (``sim.world``: float64, contiguous, the airframe's sizes; not checked here): the
    state after ``n_steps`` RK4 steps, a new array."""
    out = np.empty(x.shape[0])
    _advance(x, out, u, dt, n_steps, p.blob)
    return out


def integrate(x: np.ndarray, u: np.ndarray, dt: float, n_steps: int, p: PlantParams,
              ground: bool = True, record: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``n_steps`` RK4 steps with ``u`` held; returns (final state, recorded states or empty)."""
    x, u = _checked(x, u, p)
    return _integrate(x, u, float(dt), int(n_steps), p.scalars, p.rotor, p.inertia, p.inertia_inv,
                      p.servo_a, p.servo_b, p.servo_c, p.servo_meta, ground, record)
