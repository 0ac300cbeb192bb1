"""The uncertain tandem ("uncommon") quadrotor in closed loop, paper §4.1-4.5, (17), (20)-(24).

Thirteen uncertain parameters, in the paper's order delta_1 .. delta_13 (§4.1):
I_xx, I_yy, I_zz, m, k_fs, l_s, w_eq2, w_eq4, k_ds, k_fb, l_b, l_sh, k_db, each
``p = p_bar (1 + sigma_c delta)`` with sigma_c = 0.1 and |delta| <= 1.

The plant is (17) in the paper's own frame (x forward, y left, z up: every channel of (24) a
positive 1/(J s^2)); the body-FRD model of ``linear_model`` differs from it by a sign change of
the pitch, yaw and z rows and columns, which changes no eigenvalue and no mu. The decoupled
input u' = (L, M, N, F_z) goes through the fixed rotor mixing T_u = B1_bar^T (B1_bar B1_bar^T)^-1
(nominal parameters, §4.4) to u = (w_1..w_4, alpha_2, alpha_4), then

    [p', q', r', v_z'] = B2(delta) B1(delta) T_u u',   B2 = diag(1/I_xx, 1/I_yy, 1/I_zz, 1/m),

with the decentralized PI + lead K(s) of (25) on e = -y, y = (phi, theta, psi, z): 8 plant and
8 controller states, the 16 closed-loop eigenvalues of (26).

Two parametric forms of B1 (both with B2 exact through (20)):

- ``first_order`` (the paper's Remark R1): products of parameters expanded to first order,
  k_fs l_s = k_fs_bar l_s_bar (1 + sigma (delta_5 + delta_6)), so B1 is affine in delta, (18);
- ``exact``: the products as they are.

Their LFTs: the first-order one by the rank factorization (19) of each B1_hat_i; the exact one as
a cascade of scalings in signal-flow order (the tilts scaled by w_eq2 and w_eq4, then k_fs on
(w_2, w_4, w_eq2 alpha_2, w_eq4 alpha_4), k_fb on (w_1, w_3), k_ds, k_db, then l_s, l_b, l_sh on
the differences they multiply). Both have the block sizes 1, 1, 1, 1 (the inverted I_xx, I_yy,
I_zz, m) and 4, 2, 1, 1, 2, 2, 1, 1, 1 (delta_5 .. delta_13): 19 in all, the ranks of the
B1_hat_i, so the smallest possible. The paper's Delta_N lists delta_7 I_3 and delta_8 I_3 (one
per entry w_eq2 multiplies); the entries are one column of B1, so B1_hat_7 has rank 1 and
delta_7 I_1 is enough (the same set of closed loops; a smaller mu problem).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import tf2ss

from autopilot.allocation import Allocator, input_decoupling_matrix
from autopilot.analysis.lft import LftBuilder, StaticLft, UncertainLoop, close_loop, close_loop_actuated, stack
from params import Airframe, BadInput

#: the paper's delta_1 .. delta_13 (§4.1)
PARAMS = ("I_xx", "I_yy", "I_zz", "m", "k_fs", "l_s", "w_eq2", "w_eq4", "k_ds", "k_fb", "l_b", "l_sh", "k_db")
I_XX, I_YY, I_ZZ, M, K_FS, L_S, W_EQ2, W_EQ4, K_DS, K_FB, L_B, L_SH, K_DB = range(13)

#: which parameters multiply each entry of B1 (17) (rows L, M, N, F_z; columns w_1..w_4, alpha_2, alpha_4)
_B1_ENTRIES = {
    (0, 1): (+1, (K_FS, L_S)), (0, 3): (-1, (K_FS, L_S)), (0, 4): (+1, (K_DS, W_EQ2)), (0, 5): (-1, (K_DS, W_EQ4)),
    (1, 0): (-1, (K_FB, L_B)), (1, 2): (+1, (K_FB, L_B)), (1, 4): (+1, (K_FS, L_SH, W_EQ2)),
    (1, 5): (+1, (K_FS, L_SH, W_EQ4)),
    (2, 0): (+1, (K_DB,)), (2, 1): (+1, (K_DS,)), (2, 2): (-1, (K_DB,)), (2, 3): (-1, (K_DS,)),
    (2, 4): (-1, (K_FS, L_S, W_EQ2)), (2, 5): (+1, (K_FS, L_S, W_EQ4)),
    (3, 0): (+1, (K_FB,)), (3, 1): (+1, (K_FS,)), (3, 2): (+1, (K_FB,)), (3, 3): (+1, (K_FS,)),
}


def b1_matrix(p) -> np.ndarray:
    """B1 of (17)/(21) at the parameters p (13 values, the paper's order), paper frame (z up)."""
    p = np.asarray(p, float)
    b = np.zeros((4, 6))
    for (r, c), (sign, factors) in _B1_ENTRIES.items():
        b[r, c] = sign * np.prod(p[list(factors)])
    return b


def b1_hat(p_bar) -> dict[int, np.ndarray]:
    """The first-order (Remark R1) B1 = B1_bar + sum_i sigma delta_i B1_hat_i: B1_hat_i holds the
    nominal entries that parameter i multiplies."""
    b_bar = b1_matrix(p_bar)
    out = {}
    for i in range(4, 13):
        h = np.zeros((4, 6))
        for (r, c), (_, factors) in _B1_ENTRIES.items():
            if i in factors:
                h[r, c] = b_bar[r, c]
        out[i] = h
    return out


def paper_parameters(airframe: Airframe, allocator: Allocator) -> np.ndarray:
    """The 13 nominal values read from a tandem airframe (rotors: big front, small left, big rear,
    small right, as ``params/airframes/tandem.toml``) and its hover trim."""
    if airframe.n_rotors != 4 or list(airframe.tilting_rotors) != [1, 3]:
        raise BadInput(f"the paper's uncertain model is for the tandem layout (4 rotors, rotors 2 and 4 tilting); "
                         f"{airframe.name!r} has {airframe.n_rotors} rotors, tilting {list(airframe.tilting_rotors)}")
    r = airframe.rotors
    j = np.asarray(airframe.inertia_kg_m2, float)
    w2 = allocator.trim.rotor_speed_rad_s ** 2
    return np.array([j[0, 0], j[1, 1], j[2, 2], airframe.mass_kg, r[1].thrust_coef_n_s2, abs(r[1].position_m[1]),
                     w2[1], w2[3], r[1].drag_coef_n_m_s2, r[0].thrust_coef_n_s2, abs(r[0].position_m[0]),
                     -r[1].position_m[2], r[0].drag_coef_n_m_s2])


@dataclass(frozen=True)
class Actuators:
    """Block-diagonal state space (A, B, C) of the tandem's six actuator channels, from the
    command to what B1 (17) takes: (w_1^2 .. w_4^2, alpha_2, alpha_4)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray


def actuator_dynamics(airframe: Airframe) -> Actuators:
    """The airframe's actuators in the order of (17)'s inputs: each rotor's first-order motor lag
    (1.2), 1 / (tau s + 1), on its squared speed (the linearization of a lag on Omega: d(Omega^2)
    = 2 Omega_eq dOmega has the same pole), and each tilt servo's transfer function (1.3) as
    the file gives it (its DC gain, 1.0043 for the thesis' servo, included)."""
    if airframe.n_rotors != 4 or airframe.n_tilts != 2:
        raise BadInput(f"the paper's model has 4 rotors and 2 tilts; {airframe.name!r} has {airframe.n_rotors} and "
                       f"{airframe.n_tilts}")
    blocks = [tf2ss([1.0], [r.motor.time_constant_s, 1.0]) for r in airframe.rotors]
    blocks += [tf2ss(np.asarray(airframe.rotors[i].tilt.servo.numerator, float),
                     np.asarray(airframe.rotors[i].tilt.servo.denominator, float)) for i in airframe.tilting_rotors]
    n = sum(b[0].shape[0] for b in blocks)
    a, bb, c = np.zeros((n, n)), np.zeros((n, 6)), np.zeros((6, n))
    o = 0
    for i, (ai, bi, ci, _) in enumerate(blocks):
        k = ai.shape[0]
        a[o:o + k, o:o + k] = ai
        bb[o:o + k, i] = bi[:, 0]
        c[i, o:o + k] = ci[0]
        o += k
    return Actuators(a, bb, c)


@dataclass(frozen=True)
class Controller:
    """Block-diagonal state space of the decentralized K(s) (25), e -> u'."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray


def controller_state_space(designs) -> Controller:
    """``LoopShaping.designs`` (num/den per channel) as one block-diagonal (A, B, C, D)."""
    blocks = [tf2ss(np.asarray(d.num, float), np.asarray(d.den, float)) for d in designs]
    n = sum(b[0].shape[0] for b in blocks)
    m = len(blocks)
    a, bb, c, dd = np.zeros((n, n)), np.zeros((n, m)), np.zeros((m, n)), np.zeros((m, m))
    o = 0
    for i, (ai, bi, ci, di) in enumerate(blocks):
        k = ai.shape[0]
        a[o:o + k, o:o + k] = ai
        bb[o:o + k, i] = bi[:, 0]
        c[i, o:o + k] = ci[0]
        dd[i, i] = di[0, 0]
        o += k
    return Controller(a, bb, c, dd)


#: plant states: (phi, theta, psi, p, q, r, z, v_z) in the paper frame; outputs (phi, theta, psi, z)
_PLANT_A = np.zeros((8, 8))
_PLANT_A[0:3, 3:6] = np.eye(3)
_PLANT_A[6, 7] = 1.0
_ACCEL_ROWS = np.zeros((8, 4))
_ACCEL_ROWS[[3, 4, 5, 7], [0, 1, 2, 3]] = 1.0
_C_PLANT = np.zeros((4, 8))
_C_PLANT[[0, 1, 2, 3], [0, 1, 2, 6]] = 1.0


class UncertainTandem:
    """The closed loop of §4.5 over the 13 parameters: direct (at a given delta) and as an LFT."""

    def __init__(self, p_bar, designs, sigma_c: float = 0.1, plant=None, t_u=None):
        """``plant``: (A, B1_bar, {i: B1_hat_i}) of a linearization away from hover (the 8 x 8 state
        matrix, and the first-order B1 of the same 13 parameters, paper frame; ``sim.inprocess.
        envelope``), else the paper's hover model (17); ``t_u``: the fixed mixing (default: the
        nominal B1's, §4.4; away from hover the hover design's is kept)."""
        self.p_bar = np.asarray(p_bar, float)
        if self.p_bar.shape != (13,):
            raise ValueError("need 13 nominal parameters (paper order)")
        if not np.all(self.p_bar > 0.0):             # an airframe file's values, e.g. a zero drag coefficient
            bad = ", ".join(f"{n} = {v:g}" for n, v in zip(PARAMS, self.p_bar) if not v > 0.0)
            raise BadInput(f"the paper's model needs 13 positive nominal parameters; this airframe gives {bad}")
        if not 0.0 < sigma_c < 1.0:
            raise BadInput(f"sigma_c must be in (0, 1), got {sigma_c!r}")
        self.sigma = float(sigma_c)
        if plant is None:
            self.plant_a, self.b1_bar, self.b1_hats = _PLANT_A, b1_matrix(self.p_bar), b1_hat(self.p_bar)
        else:
            self.plant_a, self.b1_bar, self.b1_hats = (np.asarray(plant[0], float), np.asarray(plant[1], float),
                                                      dict(plant[2]))
        self.t_u = input_decoupling_matrix(self.b1_bar) if t_u is None else np.asarray(t_u, float)  # fixed (§4.4)
        self.controller = controller_state_space(designs)

    @classmethod
    def from_airframe(cls, airframe: Airframe, sigma_c: float = 0.1) -> "UncertainTandem":
        from autopilot.control.loopshaping import LoopShaping
        return cls(paper_parameters(airframe, Allocator(airframe)), LoopShaping(airframe).designs, sigma_c)

    def parameters(self, delta) -> np.ndarray:
        delta = np.asarray(delta, float)
        if delta.shape != (13,):
            raise ValueError(f"need 13 perturbations delta_1..delta_13, got shape {delta.shape}")
        return self.p_bar * (1.0 + self.sigma * delta)

    def b1(self, delta, exact: bool) -> np.ndarray:
        if exact:
            self._hover_only("the exact form")
            return b1_matrix(self.parameters(delta))
        d = np.asarray(delta, float)
        return self.b1_bar + sum(self.sigma * d[i] * h for i, h in self.b1_hats.items())

    def _hover_only(self, what: str) -> None:
        if self.plant_a is not _PLANT_A:
            raise BadInput(f"{what} is the paper's hover model's; away from hover the first-order form is used")

    def plant_gain(self, delta, exact: bool = False) -> np.ndarray:
        """B2(delta) B1(delta) T_u: u' -> (p', q', r', v_z'); diag(1/I, 1/m) when delta = 0, (24)."""
        p = self.parameters(delta)
        return np.diag(1.0 / p[:4]) @ self.b1(delta, exact) @ self.t_u

    def closed_loop(self, delta, exact: bool = False, actuators: "Actuators | None" = None) -> np.ndarray:
        """The closed-loop A built directly from the parametric plant at delta (16 x 16; with
        ``actuators`` their states too)."""
        k = self.controller
        if actuators is None:
            g = self.plant_gain(delta, exact)
            gain = StaticLft(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((4, 0)), g, (), ())
            return close_loop(self.plant_a, _ACCEL_ROWS, _C_PLANT, k.a, k.b, k.c, k.d, gain).a0
        g = np.diag(1.0 / self.parameters(delta)[:4]) @ self.b1(delta, exact)          # B2 B1(delta), 4 x 6
        gain = StaticLft(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((4, 0)), g, (), ())
        return close_loop_actuated(self.plant_a, _ACCEL_ROWS, _C_PLANT, k.a, k.b, k.c, k.d, self.t_u, actuators.a,
                                   actuators.b, actuators.c, gain).a0

    def gain_lft(self, exact: bool = False, mixed: bool = True) -> StaticLft:
        """The uncertain B2 B1 T_u as an LFT with minimal repeated real blocks (module docstring);
        ``mixed`` False: B2 B1 alone, from (w1..w4, alpha2, alpha4) (the actuators' outputs)."""
        bld = LftBuilder(4 if mixed else 6, PARAMS, self.p_bar, self.sigma)
        u = bld.inputs().times(self.t_u) if mixed else bld.inputs()      # (w1..w4, alpha2, alpha4)
        if not exact:
            rows = bld.affine(self.b1_bar, self.b1_hats, u)
        else:
            self._hover_only("the exact form")
            t2 = bld.scale(W_EQ2, u[4])
            t4 = bld.scale(W_EQ4, u[5])
            g = bld.scale(K_FS, stack(u[1], u[3], t2, t4))       # k_fs (w2, w4, w_eq2 a2, w_eq4 a4)
            h = bld.scale(K_FB, stack(u[0], u[2]))               # k_fb (w1, w3)
            d = bld.scale(K_DS, stack(u[1] - u[3], t2 - t4))     # k_ds (w2 - w4), k_ds (w_eq2 a2 - w_eq4 a4)
            e = bld.scale(K_DB, u[0] - u[2])
            f = bld.scale(L_S, stack(g[0] - g[1], g[3] - g[2]))
            lb = bld.scale(L_B, h[1] - h[0])
            lsh = bld.scale(L_SH, g[2] + g[3])
            rows = stack(f[0] + d[1], lb + lsh, d[0] + e + f[1], g[0] + g[1] + h[0] + h[1])
        acc = stack(*(bld.inverse(i, rows[i]) for i in range(4)))
        return bld.build(acc)

    def loop(self, exact: bool = False, actuators: "Actuators | None" = None) -> UncertainLoop:
        """The closed loop as M - Delta: x' = A0 x + Bw w, z = Cz x + Dzw w, w = Delta z, (23);
        with ``actuators`` (:func:`actuator_dynamics`) their states between T_u and B1 (the
        paper's §6 "dynamics of rotor speed and tilt angle control")."""
        k = self.controller
        if actuators is None:
            return close_loop(self.plant_a, _ACCEL_ROWS, _C_PLANT, k.a, k.b, k.c, k.d, self.gain_lft(exact))
        return close_loop_actuated(self.plant_a, _ACCEL_ROWS, _C_PLANT, k.a, k.b, k.c, k.d, self.t_u, actuators.a,
                                   actuators.b, actuators.c, self.gain_lft(exact, mixed=False))
