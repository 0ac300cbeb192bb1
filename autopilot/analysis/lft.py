"""Linear fractional transformations of real parametric uncertainty, paper §4.2-4.4, (18)-(23).

An uncertain static gain ``y = G(delta) u`` is held as the upper LFT

    y = F_u(S, Delta) u = (S22 + S21 Delta (I - S11 Delta)^-1 S12) u,
    Delta = diag(delta_1 I_q1, ..., delta_k I_qk)                                   (19)

(the channels of one parameter contiguous, in parameter order). ``LftBuilder`` makes S from a
signal-flow description: signals are linear in the inputs u and in the perturbation outputs w;
each uncertain operation adds perturbation channels w = delta z:

- ``scale(i, x)``: y = p_i x with p_i = p_i_bar (1 + sigma delta_i) (one channel per entry of x);
- ``inverse(i, x)``: y = x / p_i, the upper LFT (20) (one channel per entry);
- ``affine(B_bar, {i: B_hat_i}, x)``: y = (B_bar + sum_i sigma delta_i B_hat_i) x, (18), each
  B_hat_i split by its rank q_i as L_i R_i^T (SVD), so delta_i gets a block of the smallest
  possible size q_i (§4.2.1).

Composing operations is the cascade (23) of LFTs. S11 is lower triangular in creation order
(a channel's z uses only earlier channels, plus -sigma on its own channel for (20)), so the
LFT is well posed while every 1 + sigma delta_i of an inverted parameter is non-zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: public names only the tests use: checks of this module's results (docs/architecture.md §4)
DIAGNOSTICS = ("StaticLft.evaluate",)


def delta_matrix(sizes, delta) -> np.ndarray:
    """Delta = diag(delta_1 I_q1, ..., delta_k I_qk)."""
    delta = np.asarray(delta, float)
    if delta.shape != (len(sizes),):
        raise ValueError(f"need {len(sizes)} perturbations, got shape {delta.shape}")
    return np.diag(np.repeat(delta, sizes))


def upper_star(m11, m12, m21, m22, d: np.ndarray) -> np.ndarray:
    """F_u(M, Delta) = M22 + M21 Delta (I - M11 Delta)^-1 M12."""
    return m22 + m21 @ d @ np.linalg.solve(np.eye(m11.shape[0]) - m11 @ d, m12)


@dataclass(frozen=True)
class StaticLft:
    """y = F_u(S, Delta) u with Delta = diag(delta_i I_{sizes[i]}) over ``params`` (names)."""

    s11: np.ndarray
    s12: np.ndarray
    s21: np.ndarray
    s22: np.ndarray
    params: tuple[str, ...]
    sizes: tuple[int, ...]

    def evaluate(self, delta) -> np.ndarray:
        """G(delta) = S22 + S21 Delta (I - S11 Delta)^-1 S12."""
        return upper_star(self.s11, self.s12, self.s21, self.s22, delta_matrix(self.sizes, delta))


def rank_factor(p: np.ndarray, tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """P = L R^T with q = rank(P) columns (SVD; singular values below tol * s_max dropped),
    the factorization of §4.2.1 that gives delta_i its smallest block delta_i I_q."""
    u, s, vt = np.linalg.svd(np.asarray(p, float), full_matrices=False)
    if s.size == 0 or s[0] == 0.0:
        return np.zeros((p.shape[0], 0)), np.zeros((p.shape[1], 0))
    q = int(np.sum(s > tol * s[0]))
    root = np.sqrt(s[:q])
    return u[:, :q] * root, (vt[:q].T * root)


class Signal:
    """Rows of coefficients over the perturbation outputs w (so far) and the inputs u."""

    def __init__(self, w: np.ndarray, u: np.ndarray):
        self.w = np.atleast_2d(w)
        self.u = np.atleast_2d(u)

    def __len__(self) -> int:
        return self.u.shape[0]

    def __getitem__(self, idx) -> "Signal":
        idx = np.atleast_1d(np.arange(len(self))[idx])
        return Signal(self.w[idx], self.u[idx])

    def _pad(self, n: int) -> np.ndarray:
        return np.hstack([self.w, np.zeros((self.w.shape[0], n - self.w.shape[1]))])

    def __add__(self, other: "Signal") -> "Signal":
        n = max(self.w.shape[1], other.w.shape[1])
        return Signal(self._pad(n) + other._pad(n), self.u + other.u)

    def __sub__(self, other: "Signal") -> "Signal":
        return self + other.times(-1.0)

    def times(self, t) -> "Signal":
        """A constant matrix (or scalar) times the signal."""
        t = np.asarray(t, float)
        if t.ndim == 0:
            return Signal(self.w * t, self.u * t)
        return Signal(t @ self.w, t @ self.u)


def stack(*signals: Signal) -> Signal:
    n = max(s.w.shape[1] for s in signals)
    return Signal(np.vstack([s._pad(n) for s in signals]), np.vstack([s.u for s in signals]))


class LftBuilder:
    """Builds a ``StaticLft`` from uncertain operations on signals (see the module docstring)."""

    def __init__(self, n_inputs: int, params: tuple[str, ...], nominal, sigma):
        self.n_u = n_inputs
        self.params = tuple(params)
        self.nominal = np.asarray(nominal, float)
        self.sigma = np.broadcast_to(np.asarray(sigma, float), self.nominal.shape).copy()
        if self.nominal.shape != (len(self.params),):
            raise ValueError("one nominal value per parameter")
        self._z_w: list[np.ndarray] = []     # each channel's z row over w (ragged; padded at the end)
        self._z_u: list[np.ndarray] = []
        self._owner: list[int] = []          # the parameter of each channel

    def inputs(self) -> Signal:
        return Signal(np.zeros((self.n_u, 0)), np.eye(self.n_u))

    def _channels(self, param: int, z: Signal, self_coef: float = 0.0) -> np.ndarray:
        """New channels w = delta_param z (+ self_coef * w on their own z); returns their indices."""
        first = len(self._owner)
        for r in range(len(z)):
            k = len(self._owner)
            row = np.zeros(k + 1)
            row[: z.w.shape[1]] = z.w[r]
            row[k] += self_coef
            self._z_w.append(row)
            self._z_u.append(z.u[r].copy())
            self._owner.append(param)
        return np.arange(first, len(self._owner))

    def _w(self, idx: np.ndarray, coef: np.ndarray) -> Signal:
        """Signal = coef (rows x len(idx)) times the channels idx."""
        n = len(self._owner)
        w = np.zeros((coef.shape[0], n))
        w[:, idx] = coef
        return Signal(w, np.zeros((coef.shape[0], self.n_u)))

    def scale(self, param: int, x: Signal) -> Signal:
        """y = p (1 + sigma delta) x entry-wise."""
        pb, sg = self.nominal[param], self.sigma[param]
        idx = self._channels(param, x)
        return x.times(pb) + self._w(idx, pb * sg * np.eye(len(idx)))

    def inverse(self, param: int, x: Signal) -> Signal:
        """y = x / (p (1 + sigma delta)), paper (20): z = x - sigma w, y = x/p - (sigma/p) w."""
        pb, sg = self.nominal[param], self.sigma[param]
        idx = self._channels(param, x, self_coef=-sg)
        return x.times(1.0 / pb) + self._w(idx, -sg / pb * np.eye(len(idx)))

    def affine(self, b_bar: np.ndarray, b_hat: dict[int, np.ndarray], x: Signal) -> Signal:
        """y = (B_bar + sum_i sigma_i delta_i B_hat_i) x with minimal blocks, (18)-(19)."""
        y = x.times(b_bar)
        for param, bh in b_hat.items():
            left, right = rank_factor(bh)
            if left.shape[1] == 0:
                continue
            idx = self._channels(param, x.times(right.T))
            y = y + self._w(idx, self.sigma[param] * left)
        return y

    def build(self, y: Signal) -> StaticLft:
        """S of y = F_u(S, Delta) u, the channels sorted by parameter (stable within one)."""
        n = len(self._owner)
        z_w = np.zeros((n, n))
        for k, row in enumerate(self._z_w):
            z_w[k, : row.size] = row
        z_u = np.array(self._z_u).reshape(n, self.n_u)
        order = np.argsort(np.array(self._owner, int), kind="stable")
        yw = np.hstack([y.w, np.zeros((len(y), n - y.w.shape[1]))])
        sizes = tuple(int(np.sum(np.array(self._owner) == i)) for i in range(len(self.params)))
        return StaticLft(z_w[np.ix_(order, order)], z_u[order], yw[:, order], y.u.copy(), self.params, sizes)


@dataclass(frozen=True)
class UncertainLoop:
    """A closed loop with real parametric uncertainty: x' = A0 x + Bw w, z = Cz x + Dzw w,
    w = Delta z. M11(s) = Cz (sI - A0)^-1 Bw + Dzw is what mu is taken of (the robust
    stability test mu(M11(jw)) < 1, paper §4.5); A(Delta) = A0 + Bw Delta (I - Dzw Delta)^-1 Cz."""

    a0: np.ndarray
    bw: np.ndarray
    cz: np.ndarray
    dzw: np.ndarray
    params: tuple[str, ...]
    sizes: tuple[int, ...]

    def a_of(self, delta) -> np.ndarray:
        return upper_star(self.dzw, self.cz, self.bw, self.a0, delta_matrix(self.sizes, delta))

    def a_batch(self, deltas: np.ndarray) -> np.ndarray:
        """A(delta) for a stack of perturbation vectors (N x k) at once."""
        dv = np.repeat(np.asarray(deltas, float), self.sizes, axis=1)          # (N, n_w)
        x = np.eye(self.dzw.shape[0])[None] - self.dzw[None] * dv[:, None, :]
        y = np.linalg.solve(x, np.broadcast_to(self.cz, (dv.shape[0],) + self.cz.shape))
        return self.a0[None] + (self.bw[None] * dv[:, None, :]) @ y

    def m11(self, w: float) -> np.ndarray:
        n = self.a0.shape[0]
        return self.cz @ np.linalg.solve(1j * w * np.eye(n) - self.a0, self.bw) + self.dzw

    def scaled(self, scale) -> "UncertainLoop":
        """The loop for Delta' = Delta / diag(scale): delta_i = scale_i delta'_i (rows of
        M11 multiplied by the scales, the a M11 of (29) and the Delta_v scaling of skewed mu)."""
        s = np.repeat(np.asarray(scale, float), self.sizes)
        return UncertainLoop(self.a0, self.bw, s[:, None] * self.cz, s[:, None] * self.dzw, self.params, self.sizes)

    def channel_balanced(self, freqs, sweeps: int = 30) -> "UncertainLoop":
        """The same loop with each channel scaled, z' = S z, w = S^-1 w' (S diagonal, one entry per
        channel: it commutes with a repeated scalar delta_i I, so Delta, A(delta) and mu are
        unchanged), S balancing sum_w |M11(jw)| over ``freqs`` (Osborne's iteration on the
        channels). Within a repeated block the channels can differ by orders of magnitude when
        the mixing's columns do (the flight stack's allocation in the paper's units: 1e5 between
        a squared speed's and a tilt's); the per-block balancing of ``mu.MuProblem`` cannot see
        that, and its method of centers stalls on such a problem."""
        am = sum(np.abs(self.m11(float(w))) for w in freqs)
        np.fill_diagonal(am, 0.0)                      # a diagonal entry is unchanged by S
        n = am.shape[0]
        s = np.zeros(n)
        for _ in range(sweeps):
            for i in range(n):
                sc = np.exp(s)
                r = np.linalg.norm(am[i, :] / sc) * sc[i]       # row i of S M S^-1
                c = np.linalg.norm(am[:, i] * sc) / sc[i]       # column i
                if r > 1e-300 and c > 1e-300:
                    s[i] += 0.5 * math.log(c / r)
        t = np.exp(s - s.mean())
        return UncertainLoop(self.a0, self.bw / t[None, :], t[:, None] * self.cz, t[:, None] * self.dzw / t[None, :],
                             self.params, self.sizes)


def close_loop_actuated(plant_a: np.ndarray, accel_rows: np.ndarray, c_plant: np.ndarray, k_a: np.ndarray,
                        k_b: np.ndarray, k_c: np.ndarray, k_d: np.ndarray, mixing: np.ndarray,
                        act_a: np.ndarray, act_b: np.ndarray, act_c: np.ndarray, gain: StaticLft) -> UncertainLoop:
    """:func:`close_loop` with actuator dynamics between the controller and the uncertain gain:
    the controller's u' goes through the fixed ``mixing`` (T_u) into the actuators
    x_a' = A_a x_a + B_a T_u u', whose outputs y_a = C_a x_a drive x_p' = A_p x_p + E G(Delta) y_a.
    The state is [x_p; x_a; x_k]; with no actuator state (A_a empty) it is :func:`close_loop` of
    the gain G T_u."""
    npl, na, nk = plant_a.shape[0], act_a.shape[0], k_a.shape[0]
    n = npl + na + nk
    kx = np.zeros((k_c.shape[0], n))                            # u' = kx z, z = [x_p; x_a; x_k]
    kx[:, :npl] = -k_d @ c_plant
    kx[:, npl + na:] = k_c
    base = np.zeros((n, n))
    base[:npl, :npl] = plant_a
    base[npl:npl + na, npl:npl + na] = act_a
    base[npl:npl + na] += act_b @ mixing @ kx
    base[npl + na:, :npl] = -k_b @ c_plant
    base[npl + na:, npl + na:] = k_a
    ya = np.zeros((act_c.shape[0], n))
    ya[:, npl:npl + na] = act_c
    e = np.zeros((n, accel_rows.shape[1]))
    e[:npl] = accel_rows
    a0 = base + e @ gain.s22 @ ya
    return UncertainLoop(a0, e @ gain.s21, gain.s12 @ ya, gain.s11, gain.params, gain.sizes)


def close_loop(plant_a: np.ndarray, accel_rows: np.ndarray, c_plant: np.ndarray, k_a: np.ndarray, k_b: np.ndarray,
               k_c: np.ndarray, k_d: np.ndarray, gain: StaticLft) -> UncertainLoop:
    """Close x_p' = A_p x_p + E G(Delta) u', y = C_p x_p with the controller
    x_k' = A_k x_k + B_k e, u' = C_k x_k + D_k e, e = -y, where ``accel_rows`` E places the
    uncertain gain's outputs into the plant state derivative."""
    npl, nk = plant_a.shape[0], k_a.shape[0]
    kx = np.hstack([-k_d @ c_plant, k_c])                       # u' = kx [x_p; x_k]
    base = np.zeros((npl + nk, npl + nk))
    base[:npl, :npl] = plant_a
    base[npl:, :npl] = -k_b @ c_plant
    base[npl:, npl:] = k_a
    e = np.vstack([accel_rows, np.zeros((nk, accel_rows.shape[1]))])
    a0 = base + e @ gain.s22 @ kx
    return UncertainLoop(a0, e @ gain.s21, gain.s12 @ kx, gain.s11, gain.params, gain.sizes)
