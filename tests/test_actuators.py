"""EMA clutch coil: Eqs. 16-18 against closed forms, static-torque calibration, coupling to a
Clutch, energy audit, bad input."""
import math

import numpy as np
import pytest

import gearlib
from gearlib import Model, Q
from gearlib.components.actuators import (ElectromagneticActuator, calibrate_static_torque,
                                          ema_rating)
from gearlib.components.electrical import ConstantVoltage, Ground
from gearlib.components.friction import Clutch
from gearlib.components.rotational import Inertia
from gearlib.errors import ParameterError

# Table IV, in the units the paper gives
COIL = dict(A_p=Q(4.43, "in2"), N_w=600, h0=Q(0.005, "in"), R_c=14.0, N_d=4)
GEO = dict(n_disks=4, r_outer=Q(2.3125, "in"), r_inner=Q(0.5625, "in"))
MU_S, V_MAX, T_RATED = 0.12, 24.0, Q(70, "lb.ft")

# the same numbers in SI, computed here independently of the component
A_P = 4.43 * 0.0254 ** 2
H0 = 0.005 * 0.0254
RO, RD = 2.3125 * 0.0254, 0.5625 * 0.0254
CGEO = 4 * 4 * (RO ** 3 - RD ** 3) / (3 * (RO ** 2 - RD ** 2))
T_RATED_SI = 70 * 4.4482216152605 * 0.3048
K_MAG = 4e-7 * math.pi * A_P * 600 ** 2  # mu0 A_p N_w^2


def test_eq17_with_table_iv_numbers_is_24_times_the_rated_torque():
    r = ema_rating(V=V_MAX, mu_s=MU_S, **COIL, **GEO)
    I = 24.0 / 14.0
    f = K_MAG * I ** 2 / (4 * H0 ** 2)
    assert r.I == pytest.approx(I, rel=1e-12)
    assert r.f_max == pytest.approx(f, rel=1e-12)
    assert r.f_max == pytest.approx(58.9e3, rel=1e-3)
    assert r.T_static == pytest.approx(MU_S * f * CGEO, rel=1e-12)
    assert r.T_static / T_RATED_SI == pytest.approx(24.4, abs=0.1)
    assert r.L == pytest.approx(K_MAG / (2 * H0), rel=1e-12)


def test_gap_calibration_numbers():
    h_eff = calibrate_static_torque(T_static=T_RATED, V=V_MAX, mu_s=MU_S, **COIL, **GEO)
    f_req = T_RATED_SI / (MU_S * CGEO)
    assert K_MAG * (24 / 14) ** 2 / (4 * h_eff ** 2) == pytest.approx(f_req, rel=1e-12)
    assert h_eff / H0 == pytest.approx(4.94, abs=0.01)
    act = ElectromagneticActuator.calibrated(T_static=T_RATED, V=V_MAX, mu_s=MU_S, **COIL, **GEO)
    r = act.calibration
    assert act._params["h0"].value == pytest.approx(h_eff, rel=1e-14)
    assert r.T_static == pytest.approx(T_RATED_SI, rel=1e-12)
    assert r.L == pytest.approx(K_MAG / (2 * h_eff), rel=1e-12)
    assert r.L == pytest.approx(1.03, abs=0.005)
    assert r.tau == pytest.approx(r.L / 14.0, rel=1e-12)
    assert r.tau == pytest.approx(0.0736, abs=0.0005)
    assert "94.9" in str(r)


def test_saturation_calibration_numbers():
    act = ElectromagneticActuator.calibrated(T_static=T_RATED, V=V_MAX, mu_s=MU_S,
                                             by="saturation", **COIL, **GEO)
    I_sat = act._params["I_sat"].value
    assert K_MAG * I_sat ** 2 / (4 * H0 ** 2) * MU_S * CGEO == pytest.approx(T_RATED_SI, rel=1e-12)
    assert act.calibration.I_force == pytest.approx(I_sat, rel=1e-14)
    assert act.calibration.L == pytest.approx(K_MAG / (2 * H0), rel=1e-12)  # gap unchanged


def coil_circuit(act, V=V_MAX):
    m = Model("coil")
    m.src = ConstantVoltage(V=V)
    m.gnd = Ground()
    m.ema = act
    m.connect(m.src.p, m.ema.p)
    m.connect(m.ema.n, m.src.n)
    m.connect(m.src.n, m.gnd.p)
    return m


@pytest.mark.parametrize("h_d", [0.0, 2e-5])
def test_coil_current_rise_with_constant_gap(h_d):
    act = ElectromagneticActuator(**COIL, h_d=h_d, i0=0.0)
    L = K_MAG / (2 * (H0 + 4 * h_d))  # Eq. 16a with the fixed dynamic gaps
    tau = L / 14.0
    res = gearlib.simulate(coil_circuit(act), 3 * tau, rtol=1e-10, atol=1e-12, energy=True)
    t = res.time
    np.testing.assert_allclose(res["ema.L"], L, rtol=1e-12)
    np.testing.assert_allclose(res["ema.i"], 24 / 14 * (1 - np.exp(-t / tau)), atol=1e-9)
    # Eq. 16b along the trajectory (no spring: force only from the current)
    f = K_MAG * res["ema.i"] ** 2 / (4 * (H0 + 4 * h_d) ** 2)
    np.testing.assert_allclose(res["ema.fn"], f, rtol=1e-10, atol=1e-9)
    # energy: supplied = magnetic energy + resistive loss
    E = res["energy.stored"]
    assert E[-1] - E[0] == pytest.approx(0.5 * L * res.final("ema.i") ** 2, rel=1e-10)
    assert E[-1] - E[0] == pytest.approx(
        res.final("energy.supplied") - res.final("energy.dissipated"), rel=1e-7)


def test_force_law_with_separator_spring_and_saturation():
    h_d, k_s, I_sat = 1e-5, 2e5, 0.8
    act = ElectromagneticActuator(**COIL, h_d=h_d, k_s=k_s, I_sat=I_sat, i0=0.0)
    res = gearlib.simulate(coil_circuit(act), 2.0, rtol=1e-10, atol=1e-12)
    i = res["ema.i"]
    g = H0 + 4 * h_d
    f = K_MAG * np.minimum(np.abs(i), I_sat) ** 2 / (4 * g ** 2) - k_s * h_d
    np.testing.assert_allclose(res["ema.fn"], f, rtol=1e-10, atol=1e-8)
    assert res["ema.fn"][0] == pytest.approx(-k_s * h_d)  # the spring holds the pack open
    assert i[-1] > 1.5 * I_sat  # the current exceeds I_sat, the force does not follow
    assert res.final("ema.fn") == pytest.approx(K_MAG * I_sat ** 2 / (4 * g ** 2) - k_s * h_d,
                                                rel=1e-12)


@pytest.mark.parametrize("by", ["gap", "saturation"])
def test_calibrated_coil_holds_the_rated_static_torque(by):
    act = ElectromagneticActuator.calibrated("ema", T_static=T_RATED, V=V_MAX, mu_s=MU_S, by=by,
                                             i0=0.0, **COIL, **GEO)
    m = coil_circuit(act)
    m.J1 = Inertia(J=0.01, w0=5.0, phi0=0.0)
    m.J2 = Inertia(J=0.01, w0=0.0, phi0=0.0)
    m.cl = Clutch(mu_k=0.062, mu_s=MU_S, w_stb=0.001, normal_force="absolute", **GEO)
    m.connect(m.J1.flange_b, m.cl.flange_a)
    m.connect(m.cl.flange_b, m.J2.flange_a)
    m.connect(m.ema.fn, m.cl.fn_in)
    tau = act.calibration.tau
    res = gearlib.simulate(m, 12 * tau + 0.5, rtol=1e-10, atol=1e-12)
    # at the rated current the force and the clutch's static capacity are the calibrated ones
    assert res.final("ema.i") == pytest.approx(24 / 14, rel=1e-5)
    assert res.final("ema.fn") == pytest.approx(T_RATED_SI / (MU_S * CGEO), rel=1e-5)
    assert res.final("cl.tau0_max") == pytest.approx(T_RATED_SI, rel=1e-5)
    assert res.final("cl.mode") == 0  # the engaging clutch locked the two inertias
    assert res.final("J1.w") == pytest.approx(2.5, rel=1e-6)


# ---- bad input ----------------------------------------------------------------------------
@pytest.mark.parametrize("name, value", [("N_w", 0.0), ("N_w", -600.0), ("A_p", 0.0),
                                         ("A_p", -1e-3), ("R_c", 0.0), ("h0", 0.0),
                                         ("N_d", 0.0), ("h_d", -1e-5), ("I_sat", 0.0)])
def test_non_positive_coil_values(name, value):
    params = dict(COIL)
    params[name] = value
    with pytest.raises(ParameterError, match=rf"ema\.{name} .*must be >"):
        gearlib.Simulator(coil_circuit(ElectromagneticActuator(**params)))
    kwargs = dict(COIL, **GEO)
    if name in kwargs:
        kwargs[name] = value
        with pytest.raises(ParameterError, match=rf"{name} = .*must be >"):
            calibrate_static_torque(T_static=T_RATED, V=V_MAX, mu_s=MU_S, **kwargs)


def test_unit_mistakes():
    with pytest.raises(ParameterError, match=r"A_p.*unit 'in' .*not compatible.*'m2'"):
        ElectromagneticActuator(**dict(COIL, A_p=Q(4.43, "in")))
    with pytest.raises(ParameterError, match=r"T_static.*cannot convert 'lb' .*'N\.m'"):
        calibrate_static_torque(T_static=Q(70, "lb"), V=V_MAX, mu_s=MU_S, **COIL, **GEO)


def test_saturation_cannot_raise_the_force():
    with pytest.raises(ParameterError, match=r"unsaturated force .* below .*calibrate by='gap'"):
        calibrate_static_torque(T_static=Q(2000, "lb.ft"), V=V_MAX, mu_s=MU_S, by="saturation",
                                **COIL, **GEO)
    with pytest.raises(ParameterError, match=r"by must be"):
        calibrate_static_torque(T_static=T_RATED, V=V_MAX, mu_s=MU_S, by="current", **COIL, **GEO)
