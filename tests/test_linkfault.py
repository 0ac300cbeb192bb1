"""The link impairment model (the proxy's and the HIL faults'), in memory: its statistics against
the spec, determinism under a seed, corruption that breaks the CRC and mutation that keeps it,
blackouts, the rate limit, and the spec parser's refusals."""

import math

import numpy as np
import pytest

from autopilot.mavlink.dialect import packer, parse_datagram, parser
from autopilot.mavlink.linkfault import PRESETS, FaultSpec, Impairment, flip_bits, mutate_frames, parse_fault

N = 20_000


def frame(k: int) -> bytes:
    mav = packer(1, 1)
    mav.seq = k % 256
    return mav.attitude_encode(k, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav)


def run(spec, seed=1, n=N, dt=0.004):
    imp = Impairment(spec, np.random.default_rng(seed))
    sent = [frame(k) for k in range(n)]
    got = []
    for k, d in enumerate(sent):
        imp.push(k * dt, d)
        got += imp.due(k * dt)
    got += imp.due(math.inf)
    return imp, sent, got


def test_independent_loss_and_duplicates_match_their_probabilities():
    imp, sent, got = run(FaultSpec(drop=0.3, duplicate=0.05))
    c = imp.counts
    sigma = math.sqrt(0.3 * 0.7 / N)
    assert abs(c["dropped"] / N - 0.3) < 4 * sigma
    assert abs(c["duplicated"] / (N - c["dropped"]) - 0.05) < 4 * math.sqrt(0.05 * 0.95 / N)
    assert len(got) == c["out"] == N - c["dropped"] + c["duplicated"]


def test_gilbert_elliott_bursts_have_the_chains_loss_rate_and_burst_length():
    imp, sent, got = run(FaultSpec(ge_enter=0.02, ge_leave=0.25))
    lost_fraction = imp.counts["burst_dropped"] / N
    assert lost_fraction == pytest.approx(0.02 / (0.02 + 0.25), rel=0.15)      # stationary bad share
    ids = {bytes(g) for g in got}
    lost = np.array([d not in ids for d in sent])
    edges = np.flatnonzero(np.diff(lost.astype(int)))
    runs = np.diff(edges)[::2] if not lost[0] else np.diff(edges)[1::2]
    assert np.mean(runs) == pytest.approx(1 / 0.25, rel=0.15)                  # mean burst 1 / ge_leave


def test_jitter_reorders_and_the_delay_holds_everything_back():
    imp = Impairment(FaultSpec(delay_s=0.05, jitter_s=0.02), np.random.default_rng(3))
    for k in range(1000):
        imp.push(k * 0.004, frame(k))
        assert all(parse_datagram(parser(), d)[0][0].time_boot_ms <= k * 4 - 50 for d in imp.due(k * 0.004))
    out = imp.due(math.inf)
    assert out                                                            # the last 50 ms still queued
    imp2, sent, got = run(FaultSpec(jitter_s=0.02), n=2000)
    order = [parse_datagram(parser(), g)[0][0].time_boot_ms for g in got]
    assert sorted(order) == list(range(2000)) and order != sorted(order)   # all there, some overtaken


def test_the_same_seed_gives_the_same_link_another_seed_another():
    spec = PRESETS["lte"]
    a, b, c = run(spec, 7, 5000)[2], run(spec, 7, 5000)[2], run(spec, 8, 5000)[2]
    assert a == b and a != c


def test_corruption_breaks_the_crc_and_mutation_keeps_it_with_a_wrong_field():
    rng = np.random.default_rng(0)
    through = [m for k in range(2000) for m in parse_datagram(parser(), flip_bits(frame(k), rng))[0]]
    # every 1-3 bit flip is caught: the CRC fails, or a flipped message id names no known message
    # (no crc_extra to check: pymavlink returns it as UNKNOWN_<id>, which every handler drops)
    assert all(m.get_type().startswith("UNKNOWN_") for m in through)
    changed = 0
    for k in range(2000):
        f = frame(k)
        msgs, errors = parse_datagram(parser(), mutate_frames(f + frame(k + 1), rng))
        assert errors == 0 and len(msgs) == 2                             # both frames pass the CRC
        orig = parse_datagram(parser(), f)[0][0]
        changed += msgs[0].to_dict() != orig.to_dict()
    assert changed > 1900                                                 # a byte replaced by itself: 1/256


def test_blackouts_and_the_rate_limit():
    imp, _, got = run(FaultSpec(blackouts=((10.0, 22.0),)), n=10_000)          # 40 s at 250 Hz
    assert imp.counts["blackout_dropped"] == 3000 and len(got) == 7000
    size = len(frame(0)) * 8
    imp, _, got = run(FaultSpec(rate_bps=250 * size / 2), n=10_000)            # half the offered rate
    assert len(got) == pytest.approx(5000 + 125, abs=5)                       # + the first second's bucket


def test_parse_fault_presets_pairs_and_refusals():
    assert parse_fault("lossy30") == PRESETS["lossy30"]
    s = parse_fault("drop=0.05,dup=0.02,delay=20ms,jitter=0.1s,reorder=0.01,ge=0.01/0.3/0.9,blackout=10-22s,"
                    "rate=57600")
    assert (s.drop, s.duplicate, s.delay_s, s.jitter_s, s.reorder) == (0.05, 0.02, 0.02, 0.1, 0.01)
    assert (s.ge_enter, s.ge_leave, s.ge_loss, s.blackouts, s.rate_bps) == (0.01, 0.3, 0.9, ((10.0, 22.0),), 57600)
    for bad, why in (("lossy99", "not a preset"), ("drop=1.5", "drop must be a probability"),
                     ("drop=x", "not a number"), ("delay=fast", "not a duration"), ("color=red", "unknown"),
                     ("ge=0.1", "ENTER/LEAVE"), ("blackout=5", "START-END"), ("blackout=9-3", "START < END"),
                     ("drop", "not a preset"),
                     ("drop=0.1,jitter", "expected key=value"), ("jitter=100s", "must be in [0, 60] s"),
                     ("ge=0.1/0", "a burst must end")):
        with pytest.raises(ValueError, match=why.replace("[", r"\[").replace("]", r"\]")):
            parse_fault(bad)
    with pytest.raises(TypeError, match="Generator"):
        Impairment(FaultSpec(), 1)
