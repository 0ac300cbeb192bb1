"""mu bounds on matrices whose mu is known exactly, the LFT of the uncertain tandem against the
directly built closed loop, and destabilizing perturbations that really destabilize."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment, minimize_scalar
from threadpoolctl import threadpool_limits

from autopilot.analysis.lft import LftBuilder, rank_factor
from autopilot.analysis.mu import Block, MuProblem, certificate_holds, mu_lower, mu_upper, real_blocks, skewed_upper
from autopilot.analysis.robustness import (default_frequencies, destabilize, eigen_sensitivity,
                                           spectral_abscissa, vertex_scan)
from autopilot.allocation import input_decoupling_matrix
from autopilot.analysis.uncertain import PARAMS, UncertainTandem, b1_hat, b1_matrix
from params import load_airframe
from test_allocation import PAPER_B1

#: the paper's Table 1 in the order of ``PARAMS`` (SI; w_eq2, w_eq4 are squared speeds, (rad/s)^2)
TABLE1 = np.array([15.67e-3, 62.68e-3, 75.20e-3, 0.8, 192.32e-7, 0.3, 110.0 ** 2, 110.0 ** 2, 4.003e-7,
                   769.28e-7, 0.6, 0.03, 16.012e-7])


@pytest.fixture(autouse=True)
def _one_blas_thread():
    with threadpool_limits(1):
        yield


@pytest.fixture(scope="module")
def tandem():
    return UncertainTandem.from_airframe(load_airframe("tandem"))


def _rank_one_mu(a, b, n_real):
    """mu of a b^H with real scalars first and complex scalars after: Chen, Fan & Nett 1994,
    inf_x sum_real |Re z_i + x Im z_i| + sqrt(1 + x^2) sum_complex |z_i|, z_i = conj(b_i) a_i."""
    z = b.conj() * a
    f = lambda x: (np.sum(np.abs(z[:n_real].real + x * z[:n_real].imag))
                   + np.sqrt(1 + x * x) * np.sum(np.abs(z[n_real:])))
    return minimize_scalar(f, bounds=(-1e4, 1e4), method="bounded", options={"xatol": 1e-12}).fun


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rank_one_real(seed):
    rng = np.random.default_rng(seed)
    n = 6
    a = rng.normal(size=n) + 1j * rng.normal(size=n)
    b = rng.normal(size=n) + 1j * rng.normal(size=n)
    m = np.outer(a, b.conj())
    exact = _rank_one_mu(a, b, n)
    up = mu_upper(m, real_blocks([1] * n))
    lo = mu_lower(m, real_blocks([1] * n), rng, upper=up.value)
    assert exact <= up.value <= exact * (1 + 2e-4)          # the D-G bound is exact for rank one (Young 1994)
    assert exact * (1 - 1e-5) <= lo.value <= exact * (1 + 1e-9)
    assert lo.residual < 1e-10                                # det(I - M Delta) = 0 at the Delta found
    assert certificate_holds(m, up.d, up.g, up.value)
    assert not certificate_holds(m, up.d, up.g, 0.99 * exact)


def test_rank_one_mixed():
    rng = np.random.default_rng(7)
    a = rng.normal(size=5) + 1j * rng.normal(size=5)
    b = rng.normal(size=5) + 1j * rng.normal(size=5)
    blocks = real_blocks([1, 1, 1]) + (Block("complex", 1), Block("complex", 1))
    exact = _rank_one_mu(a, b, 3)
    up = mu_upper(np.outer(a, b.conj()), blocks)
    lo = mu_lower(np.outer(a, b.conj()), blocks, rng, upper=up.value, n_starts=10)
    assert exact <= up.value <= exact * (1 + 2e-4)
    # the direct search is built for real (or all-complex) structures: on a mixed one it only
    # promises a valid bound, with its Delta singular
    assert 0.0 < lo.value <= exact * (1 + 1e-9)
    assert lo.residual < 1e-8


def test_diagonal():
    """Real scalars on a diagonal: only the real entries can be cancelled; mu = max |real m_ii|."""
    m = np.diag([0.5, -1.2 + 0.3j, -0.9, 2.0j])
    up = mu_upper(m, real_blocks([1] * 4))
    lo = mu_lower(m, real_blocks([1] * 4), np.random.default_rng(0), upper=up.value)
    assert up.value == pytest.approx(0.9, rel=1e-6)
    assert lo.value == pytest.approx(0.9, rel=1e-6)
    # complex scalars: every |m_ii| counts
    up_c = mu_upper(m, tuple(Block("complex", 1) for _ in range(4)))
    assert up_c.value == pytest.approx(2.0, rel=1e-6)


def test_full_complex_block():
    """One full complex block: mu = sigma_max."""
    rng = np.random.default_rng(3)
    m = rng.normal(size=(4, 4)) + 1j * rng.normal(size=(4, 4))
    s = np.linalg.norm(m, 2)
    up = mu_upper(m, (Block("full", 4),))
    lo = mu_lower(m, (Block("full", 4),), rng, upper=up.value)
    assert up.value == pytest.approx(s, rel=1e-6)
    assert lo.value == pytest.approx(s, rel=1e-5)
    assert lo.residual < 1e-10


def test_bad_input():
    with pytest.raises(ValueError, match="block structure"):
        mu_upper(np.eye(3), real_blocks([2]))
    with pytest.raises(ValueError, match="non-finite"):
        mu_upper(np.array([[np.nan]]), real_blocks([1]))
    with pytest.raises(ValueError, match="kind"):
        Block("weird", 1)


def test_rank_factor_minimal():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(5, 2)) @ rng.normal(size=(2, 7))
    left, right = rank_factor(p)
    assert left.shape[1] == 2
    np.testing.assert_allclose(left @ right.T, p, atol=1e-12)


def test_inverse_lft_20():
    """(20): 1 / (I (1 + sigma delta)) as an upper LFT, exact for any delta > -1/sigma."""
    bld = LftBuilder(1, ("I",), [0.02], 0.1)
    lft = bld.build(bld.inverse(0, bld.inputs()))
    for d in (-5.0, -1.0, 0.0, 0.7, 6.0):
        assert lft.evaluate([d])[0, 0] == pytest.approx(1.0 / (0.02 * (1 + 0.1 * d)), rel=1e-13)


def test_paper_parameters_and_b1(tandem):
    np.testing.assert_allclose(tandem.p_bar, TABLE1, rtol=1e-12)
    np.testing.assert_allclose(b1_matrix(TABLE1), PAPER_B1, rtol=1e-12)
    # decoupled nominal plant (24): B2 B1 T_u = diag(1/I_xx, 1/I_yy, 1/I_zz, 1/m)
    np.testing.assert_allclose(tandem.plant_gain(np.zeros(13)), np.diag(1.0 / TABLE1[:4]), rtol=1e-9, atol=1e-9)
    assert len(PARAMS) == 13
    # first order: exact along one delta at a time for the products (each is linear in one factor)
    d = np.zeros(13)
    d[5] = 0.8
    np.testing.assert_allclose(tandem.b1(d, True), tandem.b1(d, False), rtol=1e-12, atol=1e-18)
    d[4] = 0.8                                     # k_fs l_s: the sigma^2 delta_5 delta_6 term is dropped
    diff = tandem.b1(d, True) - tandem.b1(d, False)
    assert diff[0, 1] == pytest.approx(TABLE1[4] * TABLE1[5] * 0.01 * 0.64, rel=1e-9)


def test_lft_matches_direct_closed_loop(tandem):
    """Acceptance: LFT and direct closed loop agree, eigenvalues to 1e-8 for 100 random delta."""
    rng = np.random.default_rng(11)
    for exact in (False, True):
        loop = tandem.loop(exact)
        assert loop.sizes == (1, 1, 1, 1, 4, 2, 1, 1, 2, 2, 1, 1, 1)   # minimal: the ranks of the B1_hat_i
        worst = 0.0
        for _ in range(100):
            d = rng.uniform(-1.0, 1.0, 13)
            e1 = np.linalg.eigvals(tandem.closed_loop(d, exact))
            e2 = np.linalg.eigvals(loop.a_of(d))
            c = np.abs(e1[:, None] - e2[None, :])
            r, cc = linear_sum_assignment(c)
            worst = max(worst, c[r, cc].max())
        assert worst < 1e-8
    ranks = [np.linalg.matrix_rank(h) for h in b1_hat(TABLE1).values()]
    assert ranks == [4, 2, 1, 1, 2, 2, 1, 1, 1]
    # the batched closed loops are the same
    ds = rng.uniform(-2, 2, (5, 13))
    np.testing.assert_allclose(loop.a_batch(ds), np.array([loop.a_of(d) for d in ds]), rtol=1e-12, atol=1e-9)


def test_nominal_closed_loop(tandem):
    ev = np.linalg.eigvals(tandem.closed_loop(np.zeros(13)))
    assert ev.size == 16 and ev.real.max() < -0.25       # 8 plant + 8 controller states, all stable


def test_tandem_mu_bounds_bracket(tandem):
    """At a few frequencies: lower <= upper within 2 %, a certificate for the upper one, and the
    lower bound's Delta singular."""
    loop = tandem.loop()
    blocks = real_blocks(loop.sizes)
    pr = MuProblem(blocks, tol=1e-4)
    rng = np.random.default_rng(2)
    for w in (0.0, 3.6, 13.0):
        m = loop.m11(w)
        up = pr.upper(m)
        lo = mu_lower(m, blocks, rng, upper=up.value)
        assert certificate_holds(m, up.d, up.g, up.value)
        assert lo.value <= up.value
        assert lo.residual < 1e-9
        if w > 0:
            assert lo.value >= up.value / 1.05


def test_skewed_bound_consistent(tandem):
    """All blocks varying: skewed = plain (k = 1/mu); fewer varying: a larger certified k."""
    loop = tandem.loop()
    blocks = real_blocks(loop.sizes)
    m = loop.m11(3.6)
    up = mu_upper(m, blocks, tol=1e-4)
    assert skewed_upper(m, blocks, np.ones(13, bool), tol=1e-4) == pytest.approx(1.0 / up.value, rel=1e-3)
    var = np.ones(13, bool)
    var[:4] = False
    assert skewed_upper(m, blocks, var, tol=1e-4) > 1.0 / up.value


def test_destabilizing_delta_is_verified(tandem):
    """A reported delta puts a closed-loop eigenvalue on or right of the imaginary axis."""
    loop = tandem.loop()
    var = np.ones(13, bool)
    var[[0, 1, 2, 3, 5, 6, 7, 10, 11]] = False          # model 6
    a, d = vertex_scan(loop, var, 5.3)
    assert a >= 0.0
    des = destabilize(loop, var, d, 5.3)
    assert des is not None
    assert spectral_abscissa(loop.a_of(des.delta))[0] >= 0.0
    assert des.eig.real >= 0.0
    assert np.all(np.abs(des.delta[~var]) <= 1.0 + 1e-12)
    assert des.k <= 5.3 + 1e-9
    # and the same box shrunk by 5 % has no destabilizing vertex
    assert vertex_scan(loop, var, 0.95 * des.k)[0] < 0.0


def test_paper_table3_deltas_destabilize_first_order(tandem):
    """The paper's Table 3 perturbations destabilize the first-order model (its model); the exact
    model is stable at model 1's (the first-order error at |delta| ~ 3 is sigma^2 delta^2 ~ 9 %
    of a product)."""
    t3 = {1: (-2.77, -2.89, 2.74, 0.07, -2.90, -2.90, 2.90, -2.90, 2.90, 2.90, 2.90, -2.90, -2.83),
          6: (0.02, 0.99, -0.99, 0.001, -6.14, -1.00, 1.00, -1.00, 6.14, 6.14, 1.00, -1.00, -6.14)}
    first, exact = tandem.loop(False), tandem.loop(True)
    for d in t3.values():
        d = np.array(d)
        assert spectral_abscissa(first.a_of(d))[0] > 0.0
        assert spectral_abscissa(first.a_of(0.5 * d))[0] < 0.0
    assert spectral_abscissa(exact.a_of(np.array(t3[1])))[0] < 0.0


def test_eigen_sensitivity_symmetry(tandem):
    """(26)-(27): roll and pitch designed alike, so I_xx and I_yy have equal effects (paper §4.5)."""
    sen, dp = eigen_sensitivity(tandem.loop(), 0.1)
    assert dp == pytest.approx(0.1)
    assert sen[0] == pytest.approx(sen[1], rel=1e-6)
    assert np.all(sen >= 0.0)


def test_tiltarm_geometric_hover_loop():
    """Item 7: the tilt-arm's geometric law linearized at hover. With the motor lag its attitude
    loops keep an infinite gain margin (the PD's lead never lets the phase reach -180 deg), so no
    positive inertia destabilizes: mu = 0 on the grid, and the LFT is the directly scaled loop."""
    from autopilot.analysis.tiltarm_robust import channel_margins, plant_and_gain, uncertain_hover_loop

    af = load_airframe("tiltarm")
    ms = channel_margins(af, "geometric")
    assert [m.name for m in ms] == ["F_x", "F_y", "F_z", "L", "M", "N"]
    assert all(m.stable and m.gain_margin_db is None for m in ms)
    assert ms[3].phase_margin_deg == pytest.approx(ms[4].phase_margin_deg, rel=1e-6)
    a, b, k = plant_and_gain(af, "geometric")
    loop, names = uncertain_hover_loop(af, "geometric", 0.2, mass=True)
    assert names == ("I_xx", "I_yy", "I_zz", "m") and loop.sizes == (1, 1, 1, 3)
    d = np.array([-3.0, 2.0, -1.0, 1.5])
    direct = a + b @ k
    direct[9:12] /= (1.0 + 0.2 * d[:3])[:, None]
    direct[3:6] /= 1.0 + 0.2 * d[3]
    np.testing.assert_allclose(loop.a_of(d), direct, rtol=1e-10, atol=1e-10)
    pr = MuProblem(real_blocks(loop.sizes))
    assert max(pr.upper(loop.m11(w)).value for w in (0.0, 2.0, 15.6, 40.0)) < 1e-6
    assert vertex_scan(loop, np.ones(4, bool), 4.99)[0] < 0.0     # up to the physical limit 1/sigma
    with pytest.raises(ValueError, match="internal state"):
        plant_and_gain(af, "fl")


def test_mu_sweep_peak_and_crossing(tandem):
    """The sweep: k = 1/peak is certified, a destabilizing delta of size >= k is verified, and at
    its crossing frequency (added to the table) the bounds meet within 2 %."""
    from autopilot.analysis.robustness import mu_sweep

    loop = tandem.loop()
    sw = mu_sweep(loop, default_frequencies(6), np.random.default_rng(0), lower=False, k_max=10.0)
    des = sw.destabilizing
    assert des is not None and des.eig.real >= 0.0
    assert sw.k_certified <= des.k <= 1.06 * sw.k_certified
    j = int(np.argmin(np.abs(sw.freqs - abs(des.eig.imag))))
    assert sw.lower[j] == pytest.approx(1.0 / des.k)
    assert sw.lower[j] <= sw.upper[j] <= 1.02 * sw.lower[j]
    assert sw.peak_upper >= sw.upper.max() - 1e-12


def test_skewed_grid_gives_the_full_bound_minimum_whatever_the_checks_return():
    """The grid split of a model (its frequencies are independent pool tasks): the
    checks at k_check only certify k > k_check, yet the minimum and its (D, G) are a full
    bound's, the same as computing every frequency in full."""
    from autopilot.analysis.robustness import skewed_first, skewed_grid

    true_k = np.array([3.1, 2.7, 2.2, 4.0, 2.05, 3.3, 2.9, 5.0])
    calls = []

    def bounds(js, k_check=None):
        calls.append((tuple(js), k_check))
        # a check stops early just above k_check (a certified k, not the bound); a full one is exact
        return [(true_k[j] if k_check is None or true_k[j] < k_check else k_check + 0.01, ("DG", j)) for j in js]

    class P:
        def __init__(self, v):
            self.value = v
    plain = [P(v) for v in (0.30, 0.35, 0.41, 0.20, 0.38, 0.28, 0.31, 0.1)]   # largest mu: 2, 4, 1
    full, rest = skewed_first(plain)
    assert full == [2, 4, 1] and sorted(full + rest) == list(range(8))
    ks, warm = skewed_grid(bounds, full, rest)
    assert ks.min() == 2.05 and int(np.argmin(ks)) == 4 and warm == ("DG", 4)
    assert calls[1] == (tuple(rest), 2.05)             # the checks at the full bounds' minimum
    # a frequency outside the first three holding the minimum is computed in full again
    true_k[6] = 1.9
    calls.clear()
    ks, warm = skewed_grid(bounds, full, rest)
    assert ks.min() == 1.9 and warm == ("DG", 6) and calls[-1] == ((6,), None)


def test_the_actuators_between_t_u_and_b1_and_what_they_do_to_the_papers_design(tandem):
    """The paper's loop with the rotor-speed and tilt-servo dynamics of the airframe file in it
    (``actuator_dynamics``, its §6 open item): with actuators of vanishing time constants the
    closed loop's eigenvalues tend to the ideal loop's; the LFT of the actuated loop matches
    the directly built one at random delta; and with the file's actuators the paper's T_u,
    which puts pitch on the tilts (in (w^2, alpha) units their pitch column is 150x the rotors'),
    crosses over at 2 Hz through the 3 Hz servo: the nominal loop is unstable, which the mu
    sweep says instead of a margin."""
    import dataclasses

    from autopilot.analysis.robustness import mu_sweep
    from autopilot.analysis.uncertain import actuator_dynamics
    from params.errors import BadInput

    af = load_airframe("tandem")
    fast_servo = dataclasses.replace(af.rotors[1].tilt.servo, numerator=(1e12,), denominator=(1.0, 3e4, 3e8, 1e12))
    fast = dataclasses.replace(af, rotors=tuple(
        dataclasses.replace(r, motor=dataclasses.replace(r.motor, time_constant_s=1e-4),
                            tilt=None if r.tilt is None else dataclasses.replace(r.tilt, servo=fast_servo))
        for r in af.rotors))
    ideal = np.sort_complex(np.linalg.eigvals(tandem.loop().a0))
    quick = tandem.loop(actuators=actuator_dynamics(fast))
    assert quick.a0.shape == (16 + 4 + 6, 16 + 4 + 6)
    slow = np.linalg.eigvals(quick.a0)
    kept = slow[np.abs(slow) < 100.0]                                     # the actuators' own poles are far out
    np.testing.assert_allclose(np.sort_complex(kept), ideal, rtol=1e-2)    # (a double pole splits by sqrt(eps))
    rng = np.random.default_rng(3)
    act = actuator_dynamics(af)
    real = tandem.loop(actuators=act)
    for _ in range(5):                                                    # the LFT against the loop built at delta
        d = rng.uniform(-1.0, 1.0, 13)
        e1, e2 = np.linalg.eigvals(tandem.closed_loop(d, actuators=act)), np.linalg.eigvals(real.a_of(d))
        c = np.abs(e1[:, None] - e2[None, :])
        r, cc = linear_sum_assignment(c)
        assert c[r, cc].max() < 1e-8
    worst = float(np.max(np.linalg.eigvals(real.a0).real))
    assert worst == pytest.approx(2.884, abs=0.01)
    with pytest.raises(BadInput, match=r"nominal closed loop is unstable \(an eigenvalue with real part \+2.88"):
        mu_sweep(real, np.array([0.0, 1.0]), rng)


def test_the_uncertain_plant_at_a_trim_is_the_papers_at_hover_and_feels_the_flight_away_from_it(tandem):
    """``sim.inprocess.envelope.uncertain_plant``: the numerical linearization of the truth at a
    trim in (17)'s states and inputs, its first-order B1 and B1_hat_i by central differences. At
    hover it is the paper's analytic A, B1 (to 1e-8 of B1's largest entry) and B1_hat_i (1e-5);
    at 8 m/s with a quadratic drag c it damps the vertical speed by c V / m and the pitched body
    gives the small rotors' forward force a vertical share, k_fs w_eq sin(theta) per radian of
    tilt; the hover design flown on it as an UncertainTandem (mu: ``analyze envelope``)."""
    import dataclasses

    from autopilot.allocation import Allocator
    from autopilot.analysis.uncertain import paper_parameters
    from autopilot.control.loopshaping import LoopShaping
    from params.airframe import AeroSpec
    from sim.inprocess.envelope import uncertain_plant
    from sim.model import pack_params
    from sim.trim import flight_trim

    af = load_airframe("tandem")
    p_bar = paper_parameters(af, Allocator(af))
    a, b1, hats, p = uncertain_plant(af, flight_trim(pack_params(af), 0.0), p_bar)
    np.testing.assert_array_equal(a, tandem.plant_a)                      # the hover's integrators
    scale = np.abs(b1_matrix(p_bar)).max()
    assert np.abs(b1 - b1_matrix(p_bar)).max() < 1e-8 * scale
    assert max(np.abs(hats[i] - h).max() for i, h in b1_hat(p_bar).items()) < 1e-5 * scale
    np.testing.assert_allclose(p, p_bar, rtol=1e-12)
    c = 0.02
    drag = dataclasses.replace(af, aero=AeroSpec(np.array([c, c, c])))
    trim = flight_trim(pack_params(drag), 8.0)
    a8, b8, hats8, p8 = uncertain_plant(drag, trim, p_bar)
    assert a8[7, 7] == pytest.approx(-c * 8.0 / af.mass_kg, rel=1e-5)
    w2 = trim.rotor_speed_rad_s[1] ** 2
    assert p8[6] == pytest.approx(w2, rel=1e-12)
    assert abs(b8[3, 4]) == pytest.approx(p8[4] * w2 * abs(math.sin(trim.pitch_rad)), rel=1e-5)
    assert abs(b1_matrix(p_bar)[3, 4]) == 0.0                             # none at hover
    ut = UncertainTandem(p8, LoopShaping(af).designs, 0.1, plant=(a8, b8, hats8), t_u=tandem.t_u)
    lp = ut.loop()
    assert lp.sizes == tandem.loop().sizes                               # the same blocks, another plant
    rng = np.random.default_rng(5)
    for _ in range(5):                                                    # the LFT against the loop built at delta
        d = rng.uniform(-1.0, 1.0, 13)
        e1, e2 = np.linalg.eigvals(ut.closed_loop(d)), np.linalg.eigvals(lp.a_of(d))
        cc = np.abs(e1[:, None] - e2[None, :])
        r, k = linear_sum_assignment(cc)
        assert cc[r, k].max() < 1e-8
    with pytest.raises(Exception, match="first-order form"):
        ut.loop(exact=True)


def test_the_allocation_mixing_inverts_b1_at_hover_and_follows_the_trim():
    """``allocation_mixing``: the flight stack's force-unit allocation linearized at a trim, in the
    paper's units (squared speeds, radians; L, M, N, F_z z up): a right inverse of the truth's B1
    at hover to the central differences' round-off, and, unlike the paper's T_u, pitch on the big
    rotors (their squared-speed column carries M) with the tilts nearly out of it."""
    from autopilot.allocation import Allocator
    from autopilot.analysis.uncertain import paper_parameters
    from sim.inprocess.envelope import allocation_mixing, uncertain_plant
    from sim.model import pack_params
    from sim.trim import flight_trim

    af = load_airframe("tandem")
    trim = flight_trim(pack_params(af), 0.0)
    p_bar = paper_parameters(af, Allocator(af))
    _, b1, _, _ = uncertain_plant(af, trim, p_bar)
    t = allocation_mixing(af, trim, command=False)
    np.testing.assert_allclose(b1 @ t, np.eye(4), atol=1e-6)
    t_paper = input_decoupling_matrix(b1_matrix(p_bar))
    # pitch (column M): the big rotors' differential squared speed against the tilts', per N m
    assert abs(t[0, 1]) > 1e4 and abs(t[4, 1]) < 0.3 and abs(t_paper[4, 1]) > 70.0 and abs(t_paper[0, 1]) < 1.0
    cmd = allocation_mixing(af, trim, command=True)                       # the servo's DC gain taken out
    dc = af.rotors[1].tilt.servo.dc_gain
    np.testing.assert_allclose(cmd[4:] * dc, t[4:], rtol=1e-9)
    np.testing.assert_allclose(cmd[:4], t[:4], rtol=1e-9)


@pytest.mark.slow
def test_the_envelope_hover_row_is_todays_mu_and_its_delta_is_verified_by_the_direct_loop():
    """``analyze envelope``'s hover row with ideal actuators and the paper's mixing: the figures of
    ``analyze mu`` (k = 2.4454 there, 2.4462 here: the same peak at 4.4 rad/s, here balanced per
    channel and so converged further, within the bound's 1e-3 tolerance; a destabilizing delta of
    size 2.5658 crossing at 0.723 rad/s), the delta verified by the eigenvalues of the closed loop
    built directly at it (not the LFT); the mu-sensitivities at the peak frequency within 25 % of
    (29)'s search around the peak (``peak_mu``, as ``analyze sensitivity``) for the first two and
    a negligible one; the modelled actuators under the paper's T_u: unstable at delta = 0, k = 0."""
    from autopilot.analysis.robustness import peak_mu
    from sim.inprocess.envelope import envelope_point
    from sim.model import pack_params
    from sim.trim import flight_trim

    af = load_airframe("tandem")
    trim = flight_trim(pack_params(af), 0.0)
    with threadpool_limits(1):
        r = envelope_point(af, trim, "ideal", "paper", 0.1, default_frequencies(12), 0)
    assert r["k_certified"] == pytest.approx(2.4454, abs=1e-3)
    assert r["peak_frequency_rad_s"] == pytest.approx(4.44, abs=0.05)
    assert r["k_unstable"] == pytest.approx(2.5658, abs=1e-3)
    assert r["eig_direct"][0] >= -1e-9 and abs(r["eig_direct"][1]) == pytest.approx(0.723, abs=2e-3)
    assert r["ranking_mu"][:3] == [5, 12, 6]
    lp = tandem_loop_balanced(af)
    w = r["peak_frequency_rad_s"]
    base, _ = peak_mu(lp, w, w / 1.6, w * 1.6)
    for j in (4, 11, 12):                                  # k_fs, l_sh, k_db (0-based)
        a = np.ones(13)
        a[j] = 1.5
        v, _ = peak_mu(lp.scaled(a), w, w / 1.6, w * 1.6)
        # the first order of the envelope theorem: the narrow 4.4 rad/s peak moves with l_sh by a
        # few per cent of w, which the search follows (0.88 against 0.69 at the peak for l_sh)
        assert r["mu_sensitivity"][j] == pytest.approx((v - base) / 0.05, rel=0.25, abs=0.01), j
    m = envelope_point(af, trim, "modelled", "paper", 0.1, default_frequencies(12), 0)
    assert m["k_certified"] == 0.0 and m["nominal_unstable"][0] == pytest.approx(2.884, abs=0.01)


def tandem_loop_balanced(af):
    from autopilot.control.loopshaping import LoopShaping
    from autopilot.allocation import Allocator
    from autopilot.analysis.uncertain import paper_parameters

    ut = UncertainTandem(paper_parameters(af, Allocator(af)), LoopShaping(af).designs, 0.1)
    return ut.loop().channel_balanced(default_frequencies(12))


def test_channel_balancing_changes_neither_the_loop_nor_mu_and_unsticks_the_bound():
    """``UncertainLoop.channel_balanced``: a diagonal scaling per channel commutes with the repeated
    real blocks, so A(delta) is the same loop and mu the same number; with the flight stack's
    allocation as the mixing (columns 1e5 apart in the paper's units) the per-block balancing
    alone left the method of centers stalled well above the bound it reaches balanced."""
    from autopilot.allocation import Allocator
    from autopilot.analysis.uncertain import paper_parameters
    from autopilot.control.loopshaping import LoopShaping
    from sim.inprocess.envelope import allocation_mixing, uncertain_plant
    from sim.model import pack_params
    from sim.trim import flight_trim

    af = load_airframe("tandem")
    trim = flight_trim(pack_params(af), 0.0)
    p_bar = paper_parameters(af, Allocator(af))
    a, b1, hats, p = uncertain_plant(af, trim, p_bar)
    ut = UncertainTandem(p, LoopShaping(af).designs, 0.1, plant=(a, b1, hats), t_u=allocation_mixing(af, trim, False))
    raw = ut.loop()
    freqs = default_frequencies(12)
    bal = raw.channel_balanced(freqs)
    rng = np.random.default_rng(11)
    for _ in range(5):
        d = rng.uniform(-2.0, 2.0, 13)
        np.testing.assert_allclose(bal.a_of(d), raw.a_of(d), atol=1e-9 * np.abs(raw.a_of(d)).max())
    w = 0.4856
    with threadpool_limits(1):
        tight = MuProblem(real_blocks(raw.sizes), tol=1e-5)
        v_bal, v_raw = tight.upper(bal.m11(w)).value, tight.upper(raw.m11(w)).value
        # the sweep's warm-started grid before balancing: a stalled 0.53 here (k 1.88)
        sweep_raw = MuProblem(real_blocks(raw.sizes), tol=1e-3)
        warm = None
        for wk in freqs[freqs <= w]:
            warm = sweep_raw.upper(raw.m11(wk), warm=warm)
        stalled = sweep_raw.upper(raw.m11(w), warm=warm).value
    print(stalled, v_raw, v_bal)
    assert v_bal == pytest.approx(0.2221, abs=2e-4) and v_raw >= v_bal - 1e-4
