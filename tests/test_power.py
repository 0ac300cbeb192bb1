"""Power and endurance (``sim.power``, ``tiltsitl analyze power``): the hover power is the model's
sum of Kq Omega^3 at the trim, momentum theory's pieces against hand values, the endurance
against the pack's stored energy, and the comparison table of docs/envelope.md."""

import dataclasses
import json
import math

import numpy as np
import pytest

from params import load_airframe
from params.errors import BadInput
from sim.battery import stored_energy_wh
from sim.cli.main import main as tiltsitl
from sim.model import pack_params
from sim.power import RHO, endurance_s, figure_of_merit, flight_power, induced_velocity
from sim.trim import hover_trim


@pytest.mark.parametrize("name", ["tiltarm", "tandem", "quadx"])
def test_the_hover_power_is_the_models_sum_of_kq_omega_cubed_at_the_trim(name):
    af = load_airframe(name)
    trim = hover_trim(pack_params(af))
    hp = flight_power(af, trim)
    want = sum(r.drag_coef_n_m_s2 * w ** 3 for r, w in zip(af.rotors, trim.rotor_speed_rad_s))
    assert hp.model_shaft_w == pytest.approx(want, rel=1e-12)
    assert hp.momentum_shaft_w == pytest.approx(want, rel=1e-9)           # FM is defined so
    ideal = sum((r.thrust_coef_n_s2 * w ** 2) ** 1.5 / math.sqrt(2 * RHO * math.pi * r.aero.radius_m ** 2)
                for r, w in zip(af.rotors, trim.rotor_speed_rad_s))
    assert hp.ideal_w == pytest.approx(ideal, rel=1e-9)
    spec = af.battery
    assert hp.electrical_model_w == pytest.approx(want / spec.motor_efficiency + spec.servo_power_w * af.n_tilts
                                                  + spec.avionics_power_w, rel=1e-12)


def test_momentum_theory_pieces_against_hand_values():
    # the tilt-arm's 10 in propeller: FM = Kt^1.5 / (Kq sqrt(2 rho pi r^2)) = 1.1999 (the file's 1.20)
    assert figure_of_merit(2.4619e-5, 2.8893e-7, 0.127) == pytest.approx(
        2.4619e-5 ** 1.5 / (2.8893e-7 * math.sqrt(2 * 1.225 * math.pi * 0.127 ** 2)), rel=1e-12)
    assert figure_of_merit(2.4619e-5, 2.8893e-7, 0.127) == pytest.approx(1.1999, abs=1e-4)
    a = math.pi * 0.15 ** 2
    assert induced_velocity(5.0, a, 0.0, 0.0) == pytest.approx(math.sqrt(5.0 / (2 * RHO * a)), rel=1e-12)
    fast = induced_velocity(5.0, a, 0.0, 40.0)                            # edgewise, fast: T / (2 rho A V)
    assert fast == pytest.approx(5.0 / (2 * RHO * a * 40.0), rel=2e-3) and fast < 5.0 / (2 * RHO * a * 40.0)
    vc = 3.0                                           # axial climb: v = -Vc/2 + sqrt((Vc/2)^2 + vh^2)
    vh2 = 5.0 / (2 * RHO * a)
    assert induced_velocity(5.0, a, vc, 0.0) == pytest.approx(-vc / 2 + math.sqrt(vc * vc / 4 + vh2), rel=1e-12)
    with pytest.raises(BadInput, match="radius"):
        figure_of_merit(1e-5, 1e-7, 0.0)
    with pytest.raises(BadInput, match="vortex ring"):
        induced_velocity(5.0, a, -1.0, 0.0)


def test_the_endurance_is_the_packs_energy_over_the_load():
    af = load_airframe("tandem")
    spec = af.battery
    p = 50.0
    t = endurance_s(af, p)
    energy = stored_energy_wh(spec) * 3600.0
    assert 0.93 * energy / p < t < energy / p                     # the sag costs a few per cent, no more
    r0 = dataclasses.replace(af, battery=dataclasses.replace(spec, internal_resistance_ohm=0.0))
    assert endurance_s(r0, p) == pytest.approx(energy / p, abs=1.0)        # no resistance: the stored energy
    assert endurance_s(af, 1e5) == 0.0                                      # beyond the pack's maximum power
    with pytest.raises(BadInput):
        endurance_s(af, math.nan)


def test_analyze_power_compares_the_tandem_with_the_quad_x_and_the_tilt_arm(tmp_path, capsys):
    out = tmp_path / "power.json"
    assert tiltsitl(["analyze", "power", "--compare", "quadx", "--compare", "tiltarm", "--drag", "0.02,0.02,0.02",
                     "--speed", "0:16:2", "--json-out", str(out), "--plot", str(tmp_path / "p.png")]) == 0
    text = capsys.readouterr().out
    doc = json.loads(out.read_text())
    rows = {r["airframe"]: r for r in doc["airframes"]}
    assert list(rows) == ["tandem", "quadx", "tiltarm"] and "best endurance" in text
    t, q = rows["tandem"], rows["quadx"]
    assert t["disk_area_m2"] == pytest.approx(q["disk_area_m2"], rel=0.01)          # equal total disc area
    assert t["hover"]["model_shaft_w"] == pytest.approx(q["hover"]["model_shaft_w"], rel=0.01)
    assert q["hover"]["ideal_w"] < 0.9 * t["hover"]["ideal_w"]                     # unequal loading costs the tandem
    fm = t["figure_of_merit"]
    assert fm["big_front"] > 0.85 > 0.7 > fm["small_left"]          # its coefficients favour the big rotors
    for r in rows.values():                                         # a best speed between hover and the top
        assert 0.0 < r["best_endurance"]["speed_m_s"] < r["best_range"]["speed_m_s"] < 16.0
        speeds = [c["speed_m_s"] for c in r["cruise"]]
        assert speeds == [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0]
    assert (tmp_path / "p.png").stat().st_size > 10_000
    assert np.isclose(rows["tiltarm"]["hover"]["ideal_w"], 114.19, atol=0.01)
