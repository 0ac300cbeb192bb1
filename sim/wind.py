"""Wind for the truth physics: a constant mean wind plus Dryden turbulence, and the drag it makes (pure, seeded).

Nothing here touches files, sockets or clocks; every random draw comes from the
``numpy.random.Generator`` passed in.

**Wind velocity.** ``wind = mean + gust``: the velocity of the air relative to the ground, world NED,
m/s (a wind blowing *from* the north at 3 m/s is ``(-3, 0, 0)``).

**Turbulence model.** The Dryden spectra of MIL-F-8785C (*Military Specification, Flying Qualities of
Piloted Airplanes*, 1980, §3.7 atmospheric disturbances, random turbulence, Dryden form) as restated
in MIL-HDBK-1797 (*Flying Qualities of Piloted Aircraft*, 1997, atmospheric disturbances), turned into time
through Taylor's frozen-turbulence hypothesis (the spatial field is convected past the vehicle at the
mean relative airspeed V, so temporal frequency omega = V * spatial frequency Omega). As forming
filters driven by white noise (s the Laplace variable, 1/s)::

    H_u(s) = sigma_u sqrt(2 L_u / (pi V))  /  (1 + (L_u/V) s)                           longitudinal
    H_v(s) = sigma_v sqrt(L_v / (pi V))  (1 + sqrt(3) (L_v/V) s) / (1 + (L_v/V) s)^2     lateral
    H_w(s) = sigma_w sqrt(L_w / (pi V))  (1 + sqrt(3) (L_w/V) s) / (1 + (L_w/V) s)^2     vertical

*Normalisation.* With these textbook gains |H(j omega)|^2 is the **one-sided** spectrum in rad/s
(variance = integral over omega from 0 to infinity), e.g. for u: integral_0^inf 2 sigma^2 T / (pi (1 +
T^2 omega^2)) d omega = sigma^2, T = L/V. Here the filters are stochastic differential equations driven
by a standard Wiener process (white noise of two-sided density 1, variance = (1/2 pi) integral over
all omega), so the ``1/pi`` is dropped: the gains used are ``sigma_u sqrt(2 T_u)`` and ``sigma sqrt(T)``.
Either way each component's stationary variance is exactly sigma^2 (tested). The autocorrelations
are R_u(tau) = sigma_u^2 exp(-tau/T_u) and R_v(tau) = sigma_v^2 (1 - tau/(2 T_v)) exp(-tau/T_v).

*Low-altitude scale lengths and intensities* (MIL-F-8785C §3.7 / MIL-HDBK-1797, h < 1000 ft, h
and L in **feet**; converted to metres here with 1 ft = 0.3048 m)::

    L_w = h,    L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = sigma (the spec's ``gust_sigma_m_s``),  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

(at h = 10 m = 32.8 ft: L_w = 10 m, L_u = L_v = 67.3 m, sigma_u / sigma_w = 1.89). The formulas
collapse as h -> 0 (L_w = h), so h below 10 ft (3.048 m) is raised to 10 ft (a choice of this module);
above 1000 ft (304.8 m) the medium/high-altitude model applies and ``WindSpec`` refuses the altitude.
sigma_w = 0.1 W_20 in the specification (W_20 the wind speed at 20 ft: 15/30/45 kt for light /
moderate / severe); here sigma is given directly.

*Airspeed V* (Taylor's hypothesis): ``WindSpec.airspeed_m_s`` when given; ``None`` (the default)
means the hovering-multicopter choice V = max(|mean wind|, ``AIRSPEED_FLOOR_M_S`` = 1 m/s): a
vehicle holding position sees the air go by at the mean wind speed, and the floor keeps the time
scales L/V finite in calm air (at 1 m/s and h = 10 m, T_u = 67 s, T_w = 10 s). The frozen-field
hypothesis itself needs V >> sigma; for a hovering vehicle in light wind it is the usual modelling
convenience, not a physical truth.

**Axes.** The turbulence axes are: u along the mean *horizontal* wind direction (north when the mean
horizontal wind is zero), v horizontal and 90 deg to its right (east for u = north), w down; a
right-handed frame rotated about the NED down axis. :meth:`Wind.set_mean` re-orients them.

**Discretisation.** Exact: the filter states sampled at t_k = k dt follow x_{k+1} = Ad x_k + w_k with
Ad = expm(A dt) (closed forms: one pole, and a double pole) and w_k ~ N(0, Qd), Qd = P - Ad P Ad^T (P
the stationary covariance, A P + P A^T + B B^T = 0), which equals the integral_0^dt e^{A s} B B^T
e^{A^T s} ds of the continuous noise. The samples therefore have the continuous process'
autocovariance at every lag k dt and variance sigma^2 at any dt (a noise held over each step, or an
Euler step, would not). The states start from their stationary distribution, so the variance holds
from t = 0. They are kept whitened (covariance I) with the first state of each filter equal to
gust / sigma, so a change of V (``set_mean`` with the automatic airspeed) keeps the process
stationary and the gust continuous in the turbulence axes (in NED it turns with the axes).

**Drag.** :func:`drag_force_ned`: quadratic drag on the air-relative velocity, see
``DEFAULT_DRAG_COEF_N_S2_M2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from params.errors import BadInput

#: public names only the tests use: the model's analytic statistics (docs/architecture.md §4)
DIAGNOSTICS = ("Wind.stationary_variance",)
FT_M = 0.3048                     #: metres per foot (exact)
LOW_ALTITUDE_MAX_M = 1000.0 * FT_M  #: 304.8 m: top of the low-altitude Dryden model
LOW_ALTITUDE_MIN_M = 10.0 * FT_M    #: 3.048 m: heights below are raised to this for the scale lengths
AIRSPEED_FLOOR_M_S = 1.0          #: lowest automatic convection speed V (see the module docstring)
MAX_WIND_M_S = 50.0               #: largest |component| of a wind (the CLIs' --wind, SIM_WIND_N/E/D)
AIR_DENSITY_KG_M3 = 1.225         #: ISA sea level

#: Quadratic drag coefficient of the thesis tilt-arm airframe (1.9 kg, ~0.6 m span), N s^2/m^2:
#: 0.5 * rho * Cd A = 0.5 * 1.225 kg/m^3 * 0.04 m^2 = 0.0245 (an assumption, the campaigns'
#: ``drag_area_m2`` default: ~0.08 m^2 frontal area of the arms, hubs, battery and frame at Cd 0.5;
#: the thesis has no aerodynamic drag). At 3 m/s relative air speed: 0.0245 * 9 = 0.22 N, ~1.2 %
#: of the weight.
DRAG_AREA_M2 = 0.04
DEFAULT_DRAG_COEF_N_S2_M2 = 0.5 * AIR_DENSITY_KG_M3 * DRAG_AREA_M2

_AXES = ("north", "east", "down")


def _check_ned(value, what: str = "wind") -> tuple[float, float, float]:
    """``value`` as three finite floats (NED, m/s); BadInput naming the component otherwise."""
    if isinstance(value, (str, bytes)):
        raise BadInput(f"{what} must be three numbers (north, east, down, m/s), got {value!r}")
    try:
        items = [float(v) for v in value]
    except (TypeError, ValueError):
        raise BadInput(f"{what} must be three numbers (north, east, down, m/s), got {value!r}") from None
    if len(items) != 3:
        raise BadInput(f"{what} must be three numbers (north, east, down, m/s), got {len(items)}: {value!r}")
    for axis, v in zip(_AXES, items):
        if not math.isfinite(v):
            raise BadInput(f"{what} {axis} must be finite, got {v!r}")
    return items[0], items[1], items[2]


def _check_scalar(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInput(f"wind {name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise BadInput(f"wind {name} must be finite, got {v!r}")
    return v


@dataclass(frozen=True)
class WindSpec:
    """The wind of a run (SI; see the module docstring for the model and the conventions).

    ``mean_ned_m_s``: the constant (mean) air velocity relative to the ground, world NED, m/s.
    ``gust_sigma_m_s``: turbulence intensity sigma_w, m/s, >= 0 (0: no turbulence, the wind is the
    mean exactly); sigma_u = sigma_v follow from the altitude. ``altitude_m``: height above ground for
    the Dryden scale lengths, m, in (0, 304.8]. ``airspeed_m_s``: the convection speed V of Taylor's
    hypothesis, m/s, > 0, or ``None`` for max(|mean|, 1 m/s).
    """

    mean_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_sigma_m_s: float = 0.0
    altitude_m: float = 10.0
    airspeed_m_s: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "mean_ned_m_s", _check_ned(self.mean_ned_m_s))
        sigma = _check_scalar("gust_sigma_m_s", self.gust_sigma_m_s)
        if sigma < 0.0:
            raise BadInput(f"wind gust_sigma_m_s must be >= 0, got {sigma!r}")
        h = _check_scalar("altitude_m", self.altitude_m)
        if not 0.0 < h <= LOW_ALTITUDE_MAX_M:
            raise BadInput(f"wind altitude_m must be in (0, {LOW_ALTITUDE_MAX_M:g}] m (the low-altitude Dryden "
                             f"model, h <= 1000 ft), got {h!r}")
        object.__setattr__(self, "gust_sigma_m_s", sigma)
        object.__setattr__(self, "altitude_m", h)
        if self.airspeed_m_s is not None:
            v = _check_scalar("airspeed_m_s", self.airspeed_m_s)
            if v <= 0.0:
                raise BadInput(f"wind airspeed_m_s must be > 0 (or None: automatic), got {v!r}")
            object.__setattr__(self, "airspeed_m_s", v)

    def convection_speed_m_s(self) -> float:
        """V of Taylor's hypothesis, m/s: ``airspeed_m_s`` or max(|mean|, ``AIRSPEED_FLOOR_M_S``)."""
        if self.airspeed_m_s is not None:
            return self.airspeed_m_s
        return max(math.hypot(*self.mean_ned_m_s), AIRSPEED_FLOOR_M_S)


def dryden_low_altitude(altitude_m: float, sigma_w_m_s: float) -> tuple[tuple[float, float, float],
                                                                        tuple[float, float, float]]:
    """MIL-F-8785C low-altitude scale lengths ``(L_u, L_v, L_w)`` (m) and intensities ``(sigma_u,
    sigma_v, sigma_w)`` (m/s) at ``altitude_m`` (m; raised to 10 ft = 3.048 m if below)."""
    h_ft = max(altitude_m, LOW_ALTITUDE_MIN_M) / FT_M
    k = 0.177 + 0.000823 * h_ft
    l_uv = FT_M * h_ft / k ** 1.2
    l_w = FT_M * h_ft
    s_uv = sigma_w_m_s / k ** 0.4
    return (l_uv, l_uv, l_w), (s_uv, s_uv, sigma_w_m_s)


def whitened_step(t: float, order: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact one-step transition ``Az`` and noise factor ``G`` (G G^T = Qz = I - Az Az^T) of a unit-sigma
    Dryden filter of time constant ``t`` = L/V (s), in whitened coordinates z (stationary covariance I)
    whose first state is the output itself (gust / sigma). Closed forms (no scipy call: a parameter
    change in flight costs well under a millisecond):

    - order 1, H = sqrt(2 T) / (1 + T s): z = gust, Az = exp(-dt/T), G = sqrt(1 - Az^2).
    - order 2, H = sqrt(T) (1 + sqrt(3) T s) / (1 + T s)^2 in controllable canonical form x1'' + (2/T) x1'
      + x1/T^2 = white noise, y = T^-1.5 (x1 + sqrt(3) T x1'): stationary P = diag(T^3/4, T/4), and the
      double pole lambda = -1/T gives Ad = expm(A dt) = e^{lambda dt} ((1 - lambda dt) I + dt A) exactly.
    """
    if order == 1:
        phi = math.exp(-dt / t)
        return np.array([[phi]]), np.array([[math.sqrt(max(1.0 - phi * phi, 0.0))]])
    a = np.array([[0.0, 1.0], [-1.0 / (t * t), -2.0 / t]])
    lam = -1.0 / t
    ad = math.exp(lam * dt) * ((1.0 - lam * dt) * np.eye(2) + dt * a)
    s = np.diag([math.sqrt(t ** 3 / 4.0), math.sqrt(t / 4.0)])     # P = S S^T
    row = t ** -1.5 * np.array([1.0, math.sqrt(3.0) * t]) @ s       # C S, |C S| = sqrt(C P C^T) = 1
    n = math.hypot(row[0], row[1])
    s = s @ (np.array([[row[0], -row[1]], [row[1], row[0]]]) / n)   # rotate so that C S = [1, 0]
    az = np.linalg.solve(s, ad @ s)
    qz = np.eye(2) - az @ az.T
    w, u = np.linalg.eigh(0.5 * (qz + qz.T))
    return az, u * np.sqrt(np.clip(w, 0.0, None))


class Wind:
    """The wind seen by the vehicle, sampled every ``dt`` (s): :meth:`step` gives mean + Dryden gust
    (world NED, m/s). States start stationary; ``rng`` is the only source of randomness (5 standard
    normals per step; with ``gust_sigma_m_s == 0`` nothing is drawn). A step is one 8 x 10 matrix-
    vector product; construction and :meth:`set_mean` build that matrix (discretized filters, turbulence axes).

    Attributes (read-only by convention): ``airspeed_m_s`` (V used), ``scale_lengths_m`` (L_u, L_v,
    L_w), ``sigmas_m_s`` (sigma_u, sigma_v, sigma_w), ``time_constants_s`` (L/V each), ``axes_ned``
    (3 x 3, columns the u, v, w axes in NED)."""

    def __init__(self, spec: WindSpec, rng: np.random.Generator, dt: float):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("Wind needs a numpy.random.Generator (seeded by the caller)")
        if not isinstance(spec, WindSpec):
            raise TypeError(f"Wind needs a WindSpec, got {type(spec).__name__}")
        dt = _check_scalar("dt", dt)
        if dt <= 0.0:
            raise ValueError(f"wind dt must be > 0 s, got {dt!r}")
        self.rng = rng
        self.dt = dt
        self.spec = spec
        self.scale_lengths_m, self.sigmas_m_s = dryden_low_altitude(spec.altitude_m, spec.gust_sigma_m_s)
        self._turbulent = spec.gust_sigma_m_s > 0.0
        self._h = np.zeros(10)                                       # [z (5 whitened states), noise (5)]
        if self._turbulent:
            self._h[:5] = rng.standard_normal(5)                     # stationary from t = 0
        self._configure()

    # -- configuration (construction and parameter changes; not the hot path) -----------------------

    def _configure(self) -> None:
        self.airspeed_m_s = self.spec.convection_speed_m_s()
        self.time_constants_s = tuple(length / self.airspeed_m_s for length in self.scale_lengths_m)
        self._mean = np.array(self.spec.mean_ned_m_s, dtype=float)
        n, e = self._mean[0], self._mean[1]
        h = math.hypot(n, e)
        cpsi, spsi = (n / h, e / h) if h > 0.0 else (1.0, 0.0)
        #: columns: the u, v, w turbulence axes in NED
        self.axes_ned = np.array([[cpsi, -spsi, 0.0], [spsi, cpsi, 0.0], [0.0, 0.0, 1.0]])
        phi = np.zeros((5, 5))
        drive = np.zeros((5, 5))
        for sl, t, order in ((slice(0, 1), self.time_constants_s[0], 1), (slice(1, 3), self.time_constants_s[1], 2),
                             (slice(3, 5), self.time_constants_s[2], 2)):
            phi[sl, sl], drive[sl, sl] = whitened_step(t, order, self.dt)
        out = np.zeros((3, 5))                                       # gust_uvw = out @ z
        out[0, 0], out[1, 1], out[2, 3] = self.sigmas_m_s
        out_ned = self.axes_ned @ out                                # gust_ned = axes_ned @ gust_uvw
        #: one matrix for the step: [z_next; gust_ned(z_next)] = [[phi, drive], [out_ned phi, out_ned drive]] [z; n]
        self._step_matrix = np.block([[phi, drive], [out_ned @ phi, out_ned @ drive]])

    def set_mean(self, mean_ned_m_s) -> None:
        """A new mean wind (world NED, m/s), validated like :class:`WindSpec`'s. Re-orients the
        turbulence axes along it and, with the automatic airspeed, re-derives V; the gust state is
        kept (the process stays stationary)."""
        self.spec = replace(self.spec, mean_ned_m_s=_check_ned(mean_ned_m_s))
        self._configure()

    @property
    def mean(self) -> np.ndarray:
        """The mean wind, world NED, m/s (a copy)."""
        return self._mean.copy()

    def stationary_variance(self) -> tuple[float, float, float]:
        """The analytic stationary variances (sigma_u^2, sigma_v^2, sigma_w^2) of the gust in the
        turbulence axes (u, v, w), m^2/s^2."""
        su, sv, sw = self.sigmas_m_s
        return su * su, sv * sv, sw * sw

    def gust_uvw(self) -> np.ndarray:
        """The current gust in the turbulence axes (u, v, w), m/s (not advanced)."""
        su, sv, sw = self.sigmas_m_s
        z = self._h
        return np.array([su * z[0], sv * z[1], sw * z[3]])

    # -- hot path --------------------------------------------------------------------------------------

    def step(self) -> np.ndarray:
        """Advance by ``dt`` and return the wind velocity (mean + gust), world NED, m/s (a new array)."""
        if not self._turbulent:
            return self._mean.copy()
        h = self._h
        h[5:] = self.rng.standard_normal(5)
        y = self._step_matrix @ h
        h[:5] = y[:5]
        return self._mean + y[5:]


def drag_force_ned(velocity_ned: np.ndarray, wind_ned: np.ndarray, coef=DEFAULT_DRAG_COEF_N_S2_M2) -> np.ndarray:
    """Quadratic drag on the air-relative velocity, world NED, N: F = -coef * v_rel * |v_rel| with
    v_rel = velocity - wind (both world NED, m/s) and |v_rel| its full 3-D norm. ``coef`` (N s^2/m^2,
    = 0.5 rho Cd A) is a scalar or a per-axis (north, east, down) triple: F_i = -coef_i v_rel_i |v_rel|.
    Zero when moving with the air; opposite to v_rel for a scalar coefficient."""
    if type(coef) is float and type(velocity_ned) is np.ndarray and type(wind_ned) is np.ndarray:
        # the world's per-sample call: in floats, the same operations in the same order as below
        # (numpy's 3-element dot sums left to right), a tenth of the numpy calls' cost
        x, y, z = velocity_ned.tolist()
        a, b, c = wind_ned.tolist()
        x, y, z = x - a, y - b, z - c
        s = math.sqrt(x * x + y * y + z * z)
        return np.array([-coef * x * s, -coef * y * s, -coef * z * s])
    rel = np.asarray(velocity_ned, dtype=float) - np.asarray(wind_ned, dtype=float)
    return -np.asarray(coef, dtype=float) * rel * math.sqrt(float(rel @ rel))
