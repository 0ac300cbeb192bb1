"""Airframe files: the shipped values, and every class of bad file rejected with file + key."""

import math
from pathlib import Path

import numpy as np
import pytest

from params import AIRFRAME_DIR, AirframeError, list_airframes, load_airframe


def test_shipped_airframes_listed():
    assert list_airframes() == ["quadx", "tandem", "tiltarm"]


def test_tiltarm_matches_thesis_table_1_3(tiltarm):
    assert tiltarm.mass_kg == 1.9
    np.testing.assert_array_equal(np.diag(tiltarm.inertia_kg_m2), [0.0074, 0.0074, 0.05])
    np.testing.assert_array_equal(tiltarm.rate_damping_n_m_s, [-0.046271, -0.046271, -0.0185])
    assert [r.spin for r in tiltarm.rotors] == [1, -1, 1, -1]
    for i, r in enumerate(tiltarm.rotors):
        # arm geometry (1.31): Rz^T((i-1) pi/2) [b 0 0]
        ang = i * math.pi / 2
        np.testing.assert_allclose(r.position_m, [0.275 * math.cos(ang), 0.275 * math.sin(ang), 0.0], atol=1e-15)
        # tilt about the arm's own x axis (1.32)
        np.testing.assert_allclose(r.tilt.axis, [math.cos(ang), math.sin(ang), 0.0], atol=1e-15)
        assert r.thrust_coef_n_s2 == 2.4619e-5 and r.drag_coef_n_m_s2 == 2.8893e-7
        assert r.torque_ratio_m == pytest.approx(0.011736, abs=5e-7)  # sigma (1.62)
        assert r.tilt.min_rad == pytest.approx(-math.radians(80)) and r.tilt.max_rad == pytest.approx(math.radians(80))
        assert r.tilt.servo.dc_gain == pytest.approx(1.0043, abs=1e-4)
        assert r.motor.speed_min_rad_s == pytest.approx(80.49)
        assert r.motor.speed_max_rad_s == pytest.approx(683.59)


def test_tandem_matches_paper_table_1(tandem):
    assert tandem.mass_kg == 0.8
    np.testing.assert_allclose(np.diag(tandem.inertia_kg_m2), [15.67e-3, 62.68e-3, 75.20e-3])
    big_f, small_l, big_r, small_r = tandem.rotors
    np.testing.assert_array_equal(big_f.position_m, [0.6, 0, 0])
    np.testing.assert_array_equal(small_l.position_m, [0, -0.3, -0.03])  # paper l_2 = [0 l_s l_sh] z-up
    np.testing.assert_array_equal(small_r.position_m, [0, 0.3, -0.03])
    assert [r.spin for r in tandem.rotors] == [1, 1, -1, -1]            # 1, 2 CW; 3, 4 CCW (§2.1)
    assert big_f.tilt is None and big_r.tilt is None
    np.testing.assert_array_equal(small_l.lateral_axis, [1, 0, 0])      # positive alpha pushes forward
    assert small_l.hover_speed_rad_s == 110.0 and small_r.hover_speed_rad_s == 110.0
    assert tandem.tilting_rotors == (1, 3)


GOOD = (AIRFRAME_DIR / "tiltarm.toml").read_text()


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad_airframe.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("old,new,key,fragment", [
    ("mass_kg = 1.9", "", "body.mass_kg", "missing (required: a number in (0, 1000] kg)"),
    ('spin = "cw"', "", "rotors[0].spin", "missing (required: one of 'cw', 'ccw')"),
    ("mass_kg = 1.9", "mass_kg = 1.9\nmass_g = 1900", "body.mass_g", "did you mean 'mass_kg'"),
    ("mass_kg = 1.9", "mass_kg = -1.9", "body.mass_kg", "(0, 1000] kg"),
    ("mass_kg = 1.9", "mass_kg = nan", "body.mass_kg", "finite"),
    ("mass_kg = 1.9", 'mass_kg = "heavy"', "body.mass_kg", "must be a number"),
    ("min_deg = -80.0, max_deg = 80.0, servo = \"hs485hb\" }\n\n[[rotors]]\nname = \"m2\"",
     "min_deg = -80.0, max_deg = 95.0, servo = \"hs485hb\" }\n\n[[rotors]]\nname = \"m2\"",
     "rotors[0].tilt.max_deg", "[0, 90] deg"),
    ("min_deg = -80.0, max_deg = 80.0, servo = \"hs485hb\" }\n\n[[rotors]]\nname = \"m2\"",
     "min_deg = 10.0, max_deg = 80.0, servo = \"hs485hb\" }\n\n[[rotors]]\nname = \"m2\"",
     "rotors[0].tilt.min_deg", "[-90, 0] deg"),
    ("time_constant_s = 0.055", "time_constant_s = 0.0", "motors.hp2814.time_constant_s", "(0, 10] s"),
    ('spin = "cw"', 'spin = "clockwise"', "rotors[0].spin", "'cw', 'ccw'"),
    ("thrust_axis = [0.0, 0.0, -1.0]\nspin = \"cw\"\nthrust_coef_n_s2 = 2.4619e-5\ndrag_coef_n_m_s2 = 2.8893e-7\nprop_inertia_kg_m2 = 9.0e-5\nmotor = \"hp2814\"\ntilt = { axis = [1.0",  # noqa: E501
     "thrust_axis = [0.0, 0.0, -2.0]\nspin = \"cw\"\nthrust_coef_n_s2 = 2.4619e-5\ndrag_coef_n_m_s2 = 2.8893e-7\nprop_inertia_kg_m2 = 9.0e-5\nmotor = \"hp2814\"\ntilt = { axis = [1.0",  # noqa: E501
     "rotors[0].thrust_axis[2]", "[-1, 1]"),
    ("tilt = { axis = [1.0, 0.0, 0.0]", "tilt = { axis = [0.0, 0.0, 1.0]", "rotors[0].tilt.axis", "perpendicular"),
    ('motor = "hp2814"', 'motor = "nope"', "rotors[0].motor", "unknown motor 'nope'"),
    ("denominator = [1.0, 28.355992, 598.45913, 4650.2325]", "denominator = [1.0, -28.3, 598.4, 4650.2]",
     "servos.hs485hb.denominator", "stable"),
    ("[0.0, 0.0, 0.05]]", "[0.0, 0.0, -0.05]]", "body.inertia_kg_m2", "positive definite"),
    ("[0.0, 0.0, 0.05]]", "[0.0, 0.0, 1e-30]]", "body.inertia_kg_m2", ">= 1e-8"),
    ('name = "m2"', 'name = " "', "rotors[1].name", "non-empty"),
    ("throttle_max_pct = 100.0\n", "throttle_max_pct = 100.0\n\n[motors.spare]\nmap_slope_rad_s_per_pct = 6.0\n"
     "map_offset_rad_s = 80.0\ntime_constant_s = 0.05\nthrottle_min_pct = 0.0\nthrottle_max_pct = 100.0\n",
     "motors.spare", "used by no rotor"),
    ('name = "m2"', 'name = "m1"', "rotors", "unique"),
])
def test_bad_airframe_rejected_with_file_and_key(tmp_path, old, new, key, fragment):
    assert old in GOOD
    path = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(AirframeError) as info:
        load_airframe(path)
    msg = str(info.value)
    assert str(path) in msg
    assert f"'{key}'" in msg
    assert fragment in msg


def test_unknown_top_level_key(tmp_path):
    path = _write(tmp_path, "colour = 'red'\n" + GOOD)
    with pytest.raises(AirframeError, match=r"bad_airframe.toml: key 'colour': unknown key"):
        load_airframe(path)


def test_unknown_name_lists_known():
    with pytest.raises(AirframeError, match="unknown airframe 'hexa'; known airframes: quadx, tandem, tiltarm"):
        load_airframe("hexa")


def test_malformed_and_missing_files(tmp_path):
    with pytest.raises(AirframeError, match="not a valid TOML file"):
        load_airframe(_write(tmp_path, "mass_kg = = 3"))
    with pytest.raises(AirframeError, match="cannot read airframe file"):
        load_airframe(tmp_path / "absent.toml")


def test_loaded_arrays_are_read_only(tiltarm):
    with pytest.raises(ValueError):
        tiltarm.rotors[0].position_m[0] = 1.0
    with pytest.raises(AttributeError):
        tiltarm.mass_kg = 2.0


def test_axes_written_to_8_digits_are_accepted_and_normalised(tmp_path):
    r = 0.70710678
    text = GOOD.replace("thrust_axis = [0.0, 0.0, -1.0]", f"thrust_axis = [0.0, {r}, -{r}]", 1)
    text = text.replace("tilt = { axis = [1.0, 0.0, 0.0]", "tilt = { axis = [1.0, 0.0, 1e-7]", 1)
    af = load_airframe(_write(tmp_path, text))
    rotor = af.rotors[0]
    assert np.linalg.norm(rotor.thrust_axis) == pytest.approx(1.0, abs=1e-15)
    assert abs(rotor.tilt.axis @ rotor.thrust_axis) < 1e-15
    assert np.linalg.norm(rotor.tilt.axis) == pytest.approx(1.0, abs=1e-15)


def test_uppercase_suffix_is_a_path(tmp_path):
    path = tmp_path / "UPPER.TOML"
    path.write_text(GOOD)
    assert load_airframe(str(path)).name == "tiltarm"


def test_numerator_leading_zeros(tmp_path):
    text = GOOD.replace("numerator = [4670.2519]", "numerator = [0.0, 0.0, 0.0, 4670.2519]")
    af = load_airframe(_write(tmp_path, text))
    assert af.rotors[0].tilt.servo.numerator == (4670.2519,)
