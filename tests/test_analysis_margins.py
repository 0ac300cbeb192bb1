"""Stability margins of the loop-shaping design (paper §4.5), checked against the closed loop."""

import json
import math

import numpy as np
import pytest

from autopilot.analysis.margins import design_margins, loop_margins
from autopilot.control.loopshaping import LoopShaping
from sim.cli import main


def _stable(num, den, k):
    return bool(np.all(np.roots(np.polyadd(den, k * np.asarray(num))).real < 0.0))


def test_margins_of_the_tandem_design_and_what_they_mean_for_the_closed_loop(tandem):
    designs = LoopShaping(tandem).designs
    for d, m in zip(designs, design_margins(designs)):
        assert m.phase_margin_deg == pytest.approx(42.0, abs=1.0)              # the paper's 42 deg
        assert m.phase_margin_deg == pytest.approx(d.phase_margin_deg, abs=1e-9)
        assert m.crossover_hz == pytest.approx(d.crossover_hz, rel=1e-9)
        assert m.gain_margin_db is None and m.stable                            # infinite upper margin
        num = d.plant_gain * np.asarray(d.num)
        den = np.polymul(d.den, [1.0, 0.0, 0.0])
        k_low = 10.0 ** (m.gain_reduction_margin_db / 20.0)
        assert _stable(num, den, k_low * 1.01) and not _stable(num, den, k_low * 0.99)
        assert all(_stable(num, den, k) for k in (1.0, 10.0, 1e3, 1e6))        # no upper limit


def test_margins_on_loops_with_known_answers():
    # L = 2 / (s + 1)^3: phase crossover at w = sqrt(3), |L| = 2/8 -> GM = 4 (12.04 dB)
    m = loop_margins("cubic", [2.0], np.polymul(np.polymul([1, 1], [1, 1]), [1, 1]))
    assert m.gain_margin_db == pytest.approx(20 * math.log10(4.0), abs=1e-9)
    assert m.phase_crossover_hz[0] * 2 * math.pi == pytest.approx(math.sqrt(3.0), rel=1e-9)
    assert m.gain_reduction_margin_db is None and m.stable
    # L = 1 / (s (s + 1)): |L| = 1 at w^4 + w^2 = 1; PM = 180 - 90 - atan(w)
    wc = math.sqrt((math.sqrt(5.0) - 1.0) / 2.0)
    m = loop_margins("type1", [1.0], [1.0, 1.0, 0.0])
    assert m.crossover_hz * 2 * math.pi == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(90.0 - math.degrees(math.atan(wc)), abs=1e-9)
    assert m.gain_margin_db is None


def test_analyze_margins_cli(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["analyze", "margins", "--json-out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "41.99 deg" in text and "inf" in text
    doc = json.loads(out.read_text())
    assert [c["name"] for c in doc["channels"]] == ["roll", "pitch", "yaw", "z"]
    assert all(c["gain_margin_db"] is None and abs(c["phase_margin_deg"] - 42.0) < 1.0 for c in doc["channels"])
