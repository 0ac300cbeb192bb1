"""The hover linearization (17): analytic from the allocation, numerical from the nonlinear physics."""

import json

import numpy as np
import pytest

from autopilot.analysis.linear_model import hover_model
from sim.cli import main
from sim.inprocess.linearize import numerical_hover_model
from test_allocation import PAPER_B1, ZUP_TO_FRD


@pytest.mark.parametrize("name", ["tandem", "tiltarm"])
def test_analytic_equals_the_numerical_jacobian(request, name):
    af = request.getfixturevalue(name)
    al = request.getfixturevalue(name + "_alloc")
    a, b = hover_model(af, al)
    an, bn = numerical_hover_model(af, al)
    np.testing.assert_allclose(a, an, atol=1e-6)
    np.testing.assert_allclose(b, bn, atol=1e-6 * np.abs(b).max())


def test_tandem_model_is_the_papers_17(tandem, tandem_alloc):
    a, b = hover_model(tandem, tandem_alloc)
    inv = np.diag([1 / 15.67e-3, 1 / 62.68e-3, 1 / 75.20e-3, 1 / 0.8])     # Table 1: I_xx, I_yy, I_zz, m
    np.testing.assert_allclose(b[[3, 4, 5, 7]], ZUP_TO_FRD @ inv @ PAPER_B1, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(a[0:3, 3:6], np.eye(3))
    assert a[6, 7] == 1.0 and np.count_nonzero(a) == 4            # no damping in the paper's model


def test_analyze_linearize_cli(tmp_path, capsys):
    out = tmp_path / "lin.json"
    assert main(["analyze", "linearize", "--json-out", str(out)]) == 0
    assert "max |B - B_num|" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["inputs"] == ["w1^2", "w2^2", "w3^2", "w4^2", "alpha2", "alpha4"]
    assert doc["max_rel_diff_B"] < 1e-6 and doc["max_abs_diff_A"] < 1e-6
