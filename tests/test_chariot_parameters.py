"""The Chariot parameter table: paper values in SI, derivations, calibration, sources, docs."""
import math
import os

import numpy as np
import pytest

from gearlib.systems.chariot import parameters as cp
from gearlib.units import parse

P = cp.chariot_parameters()

# hand-computed SI factors (exact definitions: 1 in = 0.0254 m, 1 lbf = 4.4482216152605 N)
LBF, INCH = 4.4482216152605, 0.0254
OZF_IN_S2 = LBF / 16.0 * INCH                   # kg m^2 per oz-in-s^2
LBF_IN, LBF_FT = LBF * INCH, LBF * 0.3048        # N m per lb-in, lb-ft


def test_kinematic_ratios_from_tooth_counts():
    assert P["n12"] == pytest.approx(16 / 63, rel=1e-15)
    assert P["n34"] == pytest.approx(20 / 42, rel=1e-15)
    assert P["n56"] == pytest.approx(21 / 41, rel=1e-15)
    ss = cp.steady_state()
    low = 800.0 * (16 * 20 * 21) / (63 * 42 * 41)           # Eq. 3a
    high = 800.0 * 16 / 63                                   # Eq. 3b
    assert ss["output_speed_rpm_low"] == pytest.approx(low, rel=1e-12)
    assert ss["output_speed_rpm_high"] == pytest.approx(high, rel=1e-12)
    assert round(low, 2) == 49.55 and round(high, 2) == 203.17


def test_per_motor_steady_current_from_torque_balance():
    ss = cp.steady_state()
    for gear, ratio in (("low", 16 * 20 * 21 / (63 * 42 * 41)), ("high", 16 / 63)):
        wL = 800.0 * 2 * math.pi / 60 * ratio
        TL = 360 * LBF_IN * math.tanh(1.0 * wL)
        assert ss[f"motor_current_A_{gear}"] == pytest.approx(TL * ratio / (2 * 1.1745), rel=1e-12)
    assert ss["motor_current_A_low"] == pytest.approx(1.0725, abs=1e-4)
    assert ss["motor_current_A_high"] == pytest.approx(4.3976, abs=1e-4)
    # the PID output stays far from the +-300 V limit
    assert max(ss["motor_voltage_V_low"], ss["motor_voltage_V_high"]) < 0.5 * P["V_m_max"]


@pytest.mark.parametrize("name, expected", [
    ("J_m", 0.102 * OZF_IN_S2),
    ("J_L", 96.06 * OZF_IN_S2),
    ("T_Lset", 360 * LBF_IN),
    ("T_cmax_rated", 70 * LBF_FT),
    ("T_cslip_rated", 35 * LBF_FT),
    ("R_o", 2.3125 * INCH),
    ("R_d", 0.5625 * INCH),
    ("h0", 0.005 * INCH),
    ("A_p", 4.43 * INCH ** 2),
    ("d_g2", 7.875 * INCH),
    ("Omega_set", 800 * 2 * math.pi / 60),
    ("kp", 0.01 * 60 / (2 * math.pi)),
    ("kI", 0.1 * 60 / (2 * math.pi)),
    ("kd", 0.001 * 60 / (2 * math.pi)),
    ("k_mb", 1.1745),
    ("k_c2L", 11509.0),
    ("mu0", 4e-7 * math.pi),
])
def test_imperial_and_paper_values_in_si(name, expected):
    assert P[name] == pytest.approx(expected, rel=1e-12)


def test_hand_values():
    assert P["J_m"] == pytest.approx(7.2028e-4, rel=1e-4)
    assert P["J_L"] == pytest.approx(0.67833, rel=1e-4)
    assert P["T_Lset"] == pytest.approx(40.6745, rel=1e-5)
    assert P["T_cmax_rated"] == pytest.approx(94.9073, rel=1e-5)


def test_derived_inertias_and_stiffnesses():
    rho = P["rho_steel"]
    r2 = P["d_g2"] / 2
    assert P["J_g2"] == pytest.approx(0.5 * rho * math.pi * r2 ** 2 * P["b_g12"] * r2 ** 2, rel=1e-12)
    ann = 0.5 * rho * math.pi * P["t_cd"] * (P["R_o"] ** 4 - P["R_d"] ** 4)
    assert P["J_cd1"] == pytest.approx(ann, rel=1e-12) and P["J_cd2"] == P["J_cd1"]
    Jp = math.pi * P["d_mc1"] ** 4 / 32
    assert P["k_mc1"] == pytest.approx(79.3e9 * Jp / P["L_mc1"], rel=1e-12)


def test_calibrated_static_torque_is_70_lbft():
    # Eq. 16b/17 with the calibrated gap: f = mu0 A_p N_w^2 I^2 / (4 h_eff^2), I = 24 V / 14 Ohm
    I = 24.0 / 14.0
    f = P["mu0"] * P["A_p"] * P["N_w"] ** 2 * I ** 2 / (4 * P["h_eff"] ** 2)
    geom = 4 * 4 * (P["R_o"] ** 3 - P["R_d"] ** 3) / (3 * (P["R_o"] ** 2 - P["R_d"] ** 2))
    assert P["cgeo"] == pytest.approx(geom, rel=1e-14)
    assert 0.12 * f * geom == pytest.approx(70 * LBF_FT, rel=1e-12)
    assert P["k_fn"] * I ** 2 == pytest.approx(f, rel=1e-12)
    assert P["h_eff"] / P["h0"] == pytest.approx(4.94, abs=0.01)
    assert P["L_c"] == pytest.approx(1.03, abs=0.005)
    assert P["L_c"] / P["R_c"] == pytest.approx(0.0736, abs=5e-4)
    # Eq. 17 with the nominal gap h0 gives ~24x the rated torque (the paper problem)
    f0 = P["mu0"] * P["A_p"] * P["N_w"] ** 2 * I ** 2 / (4 * P["h0"] ** 2)
    assert 0.12 * f0 * geom == pytest.approx(2319.4, rel=1e-3)
    # the slipping torque then matches Table IV's 35 lb-ft within 4 %
    assert P["mu_k"] * f * geom / (35 * LBF_FT) == pytest.approx(1.0, abs=0.04)


def test_every_parameter_has_unit_description_and_source():
    assert len(cp.PARAMETERS) >= 60
    for name, par in cp.PARAMETERS.items():
        assert name.isidentifier()
        assert par.source.strip(), name
        assert par.description.strip(), name
        assert math.isfinite(par.value), name
        parse(par.unit)                               # a valid gearlib unit string
        assert par.kind in ("paper", "assumed", "derived"), (name, par.source)
        if par.kind == "paper":
            assert par.source.startswith(("Table", "Eq.", "text")), (name, par.source)
    required = ("J_m J_g1 J_g2 J_g3 J_g4 J_g5 J_g6 J_cd1 J_cf1 J_cd2 J_cf2 J_L k_mc1 k_c1c2 k_sl "
                "k_c2L xi_s Z1 Z2 Z3 Z4 Z5 Z6 R_m L_m k_mb k_mt kp kI kd Omega_set T_Lset V_d R_o "
                "R_d N_d mu0 A_p N_w h0 h_eff R_c V_cmax mu_s mu_k Omega_stb delta T_cmax_rated "
                "t_shift t_ramp t_end").split()
    assert not [n for n in required if n not in cp.PARAMETERS]


def test_overrides():
    p = cp.chariot_parameters({"b_g12": 2 * P["b_g12"]})
    assert p["J_g2"] == pytest.approx(2 * P["J_g2"], rel=1e-12)       # derived follows input
    assert p["J_g3"] == P["J_g3"]
    p = cp.chariot_parameters({"J_g2": 0.01})                         # derived replaced
    assert p["J_g2"] == 0.01
    t = cp.parameter_table({"k_mc1": 1e4})
    assert t["k_mc1"].value == 1e4 and t["k_mc1"].kind == "override"
    p = cp.chariot_parameters({"T_cmax_rated": 2 * P["T_cmax_rated"]})  # recalibrates the gap
    assert p["h_eff"] == pytest.approx(P["h_eff"] / math.sqrt(2), rel=1e-12)
    with pytest.raises(KeyError, match="k_mc1"):
        cp.chariot_parameters({"k_mc": 1.0})
    with pytest.raises(TypeError):
        cp.chariot_parameters({"J_L": "heavy"})
    assert cp.chariot_parameters() == P                               # no state kept


def test_paper_matrices_and_natural_frequencies():
    M, K = cp.paper_matrices()
    assert M[0, 0] == pytest.approx(2 * (P["J_m"] + P["J_g1"]) + P["n12"] ** 2 * P["J_g2"], rel=1e-14)
    assert np.allclose(K, K.T)
    ev = np.linalg.eigvalsh(K)
    assert np.sum(np.abs(ev) < 1e-9 * ev.max()) == 2 and ev.min() > -1e-9 * ev.max()
    f = cp.natural_frequencies()
    assert f["all slipping"][:2] == [0.0, 0.0] and f["low gear"][0] == 0.0
    assert max(max(v) for v in f.values()) < 1000.0                   # highest mode <= 1 kHz


def test_docs_table_in_sync():
    path = os.path.join(os.path.dirname(__file__), "..", "docs", "chariot_parameters.md")
    with open(path) as fh:
        text = fh.read()
    a = text.index(cp.DOC_BEGIN) + len(cp.DOC_BEGIN)
    b = text.index(cp.DOC_END)
    assert text[a:b].strip() == cp.markdown_table().strip(), \
        "regenerate with: python -m gearlib.systems.chariot.parameters --write-docs"
