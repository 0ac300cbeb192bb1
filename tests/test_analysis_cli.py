"""``tiltsitl analyze uncertain-model | mu | skewed``: the JSON documents the issue specifies, the
verified deltas, and clear refusals of bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from autopilot.analysis.uncertain import UncertainTandem
from params import load_airframe


def _run(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "sim.cli", "analyze", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_uncertain_model_json(tmp_path):
    out = tmp_path / "um.json"
    r = _run("uncertain-model", "--samples", "100", "--json-out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert [p["name"] for p in doc["parameters"]][:4] == ["I_xx", "I_yy", "I_zz", "m"]
    for form in doc["forms"]:
        assert form["n_channels"] == 19
        assert form["max_eig_diff"] < 1e-8                  # acceptance: LFT vs direct, 100 random delta


@pytest.mark.e2e                      # the whole command and its two worker processes: with the CPU group
@pytest.mark.slow
@pytest.mark.seconds(45)
def test_skewed_json_every_delta_destabilizes(tmp_path):
    """Acceptance: the six models with both bounds, a verified delta each, the run time."""
    out = tmp_path / "sk.json"
    r = _run("skewed", "--models", "paper", "--json-out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads(out.read_text())
    assert [m["model"] for m in doc["models"]] == [1, 2, 3, 4, 5, 6]
    loop = UncertainTandem.from_airframe(load_airframe("tandem")).loop(False)
    for m in doc["models"]:
        assert set(m) >= {"model", "fixed", "varying", "k_stable", "k_unstable", "delta", "eig_at_delta", "seconds"}
        assert len(m["delta"]) == 13
        assert m["k_stable"] <= m["k_unstable"] <= 1.06 * m["k_stable"]
        d = np.array(m["delta"])
        fixed = np.array(m["fixed"], int) - 1
        assert np.all(np.abs(d[fixed]) <= 1.0 + 1e-12)
        ev = np.linalg.eigvals(loop.a_of(d))
        assert ev.real.max() >= 0.0                          # re-verified here, from the JSON alone
        assert m["eig_at_delta"][0] >= 0.0
    # Table 2's model 6: certified and destabilizing sizes within 5 %; the paper's Table 3
    # reports 6.14 (its lower-bound algorithm's delta)
    m6 = doc["models"][5]
    assert m6["k_unstable"] <= 1.05 * m6["k_stable"] and 4.5 < m6["k_unstable"] < 6.5
    ks = [m["k_unstable"] for m in doc["models"]]
    assert ks[0] < ks[3] < ks[4] < ks[5]                     # fixing parameters buys tolerance
    assert "verified" in r.stdout


def test_skewed_refuses_a_sigma_whose_plain_bound_does_not_certify_the_unit_box():
    """A user's --sigma (allowed in (0, 1)) that leaves nothing to skew is their input: exit 2."""
    r = _run("skewed", "--sigma", "0.9", "--points", "2", "--jobs", "1")
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        "tiltsitl: error: with sigma 0.9 the plain mu bound is 3.123 >= 1 at w = 0.3 rad/s: the unit box is not "
        "certified, so there is no skewed bound to compute; choose a smaller --sigma")


def test_the_uncertain_model_names_an_airframe_value_it_cannot_take():
    """A tandem file whose drag coefficient is 0 (the airframe loader allows it) is bad input."""
    from params import BadInput

    p_bar = np.ones(13)
    p_bar[8] = 0.0
    with pytest.raises(BadInput, match=r"positive nominal parameters; this airframe gives k_ds = 0$"):
        UncertainTandem(p_bar, designs=None)


def test_mu_tiltarm_json(tmp_path):
    out = tmp_path / "mu.json"
    r = _run("mu", "--airframe", "tiltarm", "--points", "6", "--no-lower", "--json-out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["parameters"] == ["I_xx", "I_yy", "I_zz"] and doc["sigma_c"] == pytest.approx(0.2)
    assert doc["peak_upper"] < 1e-6 and doc["k_unstable"] is None
    assert "no destabilizing delta" in r.stdout


@pytest.mark.parametrize("args, message", [
    (("mu", "--sigma", "1.5"), "sigma must be in (0, 1)"),
    (("skewed", "--models", "mine"), "unknown model set 'mine' (one of: paper)"),
    (("skewed", "--airframe", "tiltarm"), "not a tandem"),
])
def test_bad_input(args, message):
    r = _run(*args, timeout=120)
    assert r.returncode != 0
    assert message in r.stderr + r.stdout
