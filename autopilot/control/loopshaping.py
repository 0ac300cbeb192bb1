"""Loop-shaping PI + lead control of the paper (§4.5, (24)-(25)), for under-actuated airframes
such as the tandem, with an outer horizontal position loop.

Inner loops, designed at start-up from the *belief* airframe: after the rotor mixing T_u the
plant is decoupled, ``P = diag(1/(I_xx s^2), 1/(I_yy s^2), 1/(I_zz s^2), 1/(m s^2))`` (24), and
each channel gets

    K_lead = p_lead (s / (2 pi f_bw / 3) + 1) / (s / (2 pi 3 f_bw) + 1)      (25)
    K_int  = (s + 2 pi f_bw / 5) / s,         K = K_int K_lead

with p_lead such that |G K_lead(j 2 pi f_bw)| = 1 and f_bw = 2, 2, 0.4, 0.25 Hz for roll,
pitch, yaw and z. The lead's maximum phase, atan(3) - atan(1/3) = 53.1 deg, sits at f_bw; the
PI costs atan(1/5) = 11.3 deg there, so the phase margin is about 42 deg, as the paper says
(the exact figure, at the true crossover of K_int K_lead G, is reported by the design).

The channel outputs are the decoupled inputs u' = (L, M, N, F_z) in body FRD, i.e. a wrench
request; the allocation (the minimum-norm change from hover trim, the same decoupling as
T_u = B1^T (B1 B1^T)^-1 restricted to these four rows, plus F_x = 0) turns it into rotor speeds
and tilts. The tandem's effectiveness has no F_y column (rank 5), so F_x and F_y are requested
as zero.

Outer loop (not in the paper; our choice): the tandem cannot push sideways, so y goes through
roll, and x through pitch as well, like a standard quadrotor. The small rotors' tilt could push
forward, but their thrust is 6 % of the weight (2 x 0.23 N at hover), so they make at most
~0.33 N (0.04 g) of F_x and are better spent on yaw. A PD on position (natural frequency 1.2
rad/s, damping 0.9, well below the 2 Hz attitude loops) plus the reference acceleration gives a
desired horizontal acceleration a; the small-angle map from a thrust tilted by (roll, pitch) at
yaw psi, ``pitch_d = -(a_n cos psi + a_e sin psi) / g``, ``roll_d = (-a_n sin psi + a_e cos psi) / g``
(NED, FRD), with psi the measured yaw, gives the attitude set-point, limited to 25 deg; its yaw
is the set-point's. The set-point's own roll and pitch are not used (the airframe cannot hold
them while keeping position). Errors are set-point - measured
Z-Y-X Euler angles (the paper's linear model is in Euler angles, (15)-(17)).

The compensators are discretised with the bilinear (Tustin) transform at the controller rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.control.registry import Param, control_law
from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import rot_to_euler
from params import Airframe, BadInput

#: (name, f_bw in Hz) per channel, paper §4.5
BANDWIDTHS_HZ = (("roll", 2.0), ("pitch", 2.0), ("yaw", 0.4), ("z", 0.25))


@dataclass(frozen=True)
class ChannelDesign:
    """One channel's PI + lead compensator K(s) = num/den and its margins on G = 1/(J s^2)."""

    name: str
    f_bw_hz: float
    plant_gain: float
    p_lead: float
    num: np.ndarray
    den: np.ndarray
    crossover_hz: float
    phase_margin_deg: float

    def loop(self, w: np.ndarray) -> np.ndarray:
        """Open-loop L(jw) = K(jw) G(jw)."""
        s = 1j * np.asarray(w, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s) * self.plant_gain / s ** 2


def design_channel(name: str, f_bw_hz: float, inertia: float) -> ChannelDesign:
    """Paper (25): lead zero at f_bw/3, pole at 3 f_bw, PI zero at f_bw/5; |G K_lead(j w_bw)| = 1."""
    if not (f_bw_hz > 0.0 and inertia > 0.0):
        raise BadInput(f"channel {name}: bandwidth and inertia must be positive")
    wb = 2.0 * math.pi * f_bw_hz
    wz, wp, wi = wb / 3.0, 3.0 * wb, wb / 5.0
    g = 1.0 / inertia
    lead_shape = abs((1j * wb / wz + 1.0) / (1j * wb / wp + 1.0))
    p_lead = 1.0 / (abs(g / (1j * wb) ** 2) * lead_shape)
    # K = p_lead (s/wz + 1)/(s/wp + 1) * (s + wi)/s
    num = p_lead * np.polymul([1.0 / wz, 1.0], [1.0, wi])
    den = np.polymul([1.0 / wp, 1.0], [1.0, 0.0])
    d = ChannelDesign(name, f_bw_hz, g, p_lead, num, den, 0.0, 0.0)
    from scipy.optimize import brentq     # here: scipy costs a second at every start-up

    wc = brentq(lambda w: abs(d.loop(np.array([w]))[0]) - 1.0, wb / 10.0, wb * 10.0, xtol=1e-12)
    pm = 180.0 + math.degrees(np.angle(d.loop(np.array([wc]))[0]))
    return ChannelDesign(name, f_bw_hz, g, p_lead, num, den, wc / (2.0 * math.pi), pm)


class _DiscreteSISO:
    """x+ = A x + B e, u = C x + D e (Tustin discretisation of num/den)."""

    def __init__(self, num: np.ndarray, den: np.ndarray, dt: float):
        from scipy.signal import cont2discrete, tf2ss

        a, b, c, d = tf2ss(num, den)
        ad, bd, cd, dd, _ = cont2discrete((a, b, c, d), dt, method="bilinear")
        self.a, self.b, self.c, self.d = ad, bd[:, 0], cd[0], float(dd[0, 0])
        self.x = np.zeros(ad.shape[0])

    def reset(self) -> None:
        self.x[:] = 0.0

    def step(self, e: float) -> float:
        u = float(self.c @ self.x) + self.d * e
        self.x = self.a @ self.x + self.b * e
        return u


@control_law("loopshaping", "paper §4.5 PI + lead per axis with T_u decoupling, outer position loop (tandem)",
             parameters=(
                 Param("LS_POS_WN", 1.2, 0.05, 10.0, "rad/s", "outer position loop natural frequency (tandem)",
                       "pos_wn"),
                 Param("LS_POS_ZETA", 0.9, 0.1, 3.0, "", "outer position loop damping", "pos_zeta"),
                 Param("LS_MAX_TILT", 0.4363323129985824, 0.01, 1.2, "rad",
                       "largest body tilt the outer loop asks (25 deg)", "max_tilt_rad")),
             hover_fallback=True,
             # its compensators are discretised at the loop's rate (Tustin)
             build=lambda cls, ctx, **o: cls(ctx.airframe, rate_hz=ctx.rate_hz, **o))
class LoopShaping:
    """Paper §4.5 inner loops + an outer horizontal position loop; returns a wrench request."""

    name = "loopshaping"

    def __init__(self, airframe: Airframe, rate_hz: float = 100.0, pos_wn: float = 1.2,
                 pos_zeta: float = 0.9, max_tilt_rad: float = math.radians(25.0)):
        if not rate_hz > 0.0:
            raise ValueError(f"controller rate must be positive, got {rate_hz!r}")
        self.mass = airframe.mass_kg
        self.g = airframe.gravity_m_s2
        j = np.diag(np.asarray(airframe.inertia_kg_m2))
        inertias = (j[0], j[1], j[2], airframe.mass_kg)
        self.designs = tuple(design_channel(n, f, i) for (n, f), i in zip(BANDWIDTHS_HZ, inertias))
        self.dt = 1.0 / rate_hz
        self._k = [_DiscreteSISO(d.num, d.den, self.dt) for d in self.designs]
        self.kp = pos_wn ** 2
        self.kd = 2.0 * pos_zeta * pos_wn
        self.max_tilt = max_tilt_rad
        self._t_last: float | None = None

    def reset(self) -> None:
        for k in self._k:
            k.reset()
        self._t_last = None

    def attitude_setpoint(self, state: VehicleState, sp: Setpoint) -> np.ndarray:
        """(roll, pitch, yaw) wanted: the outer position loop plus the set-point's yaw."""
        yaw = rot_to_euler(sp.rotation)[2]
        yaw_now = rot_to_euler(state.rotation)[2]      # the thrust tilts in the body's heading
        a = sp.acceleration + self.kp * (sp.position - state.position) + self.kd * (sp.velocity - state.velocity)
        c, s = math.cos(yaw_now), math.sin(yaw_now)
        pitch = -(a[0] * c + a[1] * s) / self.g
        roll = (-a[0] * s + a[1] * c) / self.g
        lim = self.max_tilt
        return np.array([min(max(roll, -lim), lim), min(max(pitch, -lim), lim), yaw])

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint:
        if self._t_last is not None and abs(state.t - self._t_last - self.dt) > 0.01 * self.dt:
            raise ValueError(f"loopshaping was discretised for {1 / self.dt:g} Hz; samples came "
                             f"{state.t - self._t_last:g} s apart")
        self._t_last = state.t
        if not sp.armed:
            for k in self._k:           # no integral wind-up while the motors are off
                k.reset()
        eta = rot_to_euler(state.rotation)
        eta_d = self.attitude_setpoint(state, sp)
        e = eta_d - eta
        e[2] = (e[2] + math.pi) % (2.0 * math.pi) - math.pi
        ez = sp.position[2] - state.position[2]
        u = [k.step(v) for k, v in zip(self._k, (e[0], e[1], e[2], ez))]
        tilt = max(math.cos(eta[0]) * math.cos(eta[1]), 0.5)
        fz = -self.mass * (self.g - sp.acceleration[2]) / tilt + u[3]
        return WrenchSetpoint(t=state.t, force=np.array([0.0, 0.0, fz]), torque=np.array(u[:3]))
