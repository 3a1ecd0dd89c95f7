"""The assembled Chariot gearbox against closed forms and independent references (issue 5).

- the model linearised per mode gives the paper's Eq. 10 (bull gear counted once);
- steady states: tooth-count kinematics, per-motor current from the torque balance;
- energy balance across both shifts;
- both scenarios: mode sequences, end states, CLI files;
- the hand-written SciPy model (benchmarks/scipy_chariot.py) for both shifts;
- the shift metrics of systems/chariot/metrics.py on closed-form signals.
"""
import csv
import math
import os
import sys

import numpy as np
import pytest

import gearlib
from gearlib.cli import main as cli_main
from gearlib.components.friction import BACKWARD, FORWARD, FREE, STUCK
from gearlib.linear import mechanical_matrices
from gearlib.steady import steady_state
from gearlib.systems.chariot import metrics, model, scenarios
from gearlib.systems.chariot.parameters import chariot_parameters, paper_matrices

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))   # the benchmarks package
from benchmarks import scipy_chariot as sc                           # noqa: E402

P = chariot_parameters()
RPM = 60.0 / (2.0 * math.pi)
LOW = (16 / 63) * (20 / 42) * (21 / 41)     # Eq. 3a, magnitude
HIGH = 16 / 63                              # Eq. 3b
#: the paper's coordinates (Eq. 9) as gearlib variables
Q = ["motor1.rotor.phi", "cd1.phi", "cf1.phi", "cd2.phi", "cf2.phi", "load.phi"]
#: energy audit and scenario runs: tighter than the CLI's rtol = 1e-7 (see test_energy_balance)
RTOL, ATOL = 1e-8, 1e-10


@pytest.fixture(scope="module")
def sim():
    return gearlib.Simulator(model.build())


@pytest.fixture(scope="module")
def runs():
    """Both scenarios with the energy audit, one simulator (the mode DAEs are shared)."""
    s = gearlib.Simulator(model.build(), energy=True, rtol=RTOL, atol=ATOL, dt=1e-3)
    return {name: scenarios.run(name, s) for name in ("upshift", "downshift")}


@pytest.fixture(scope="module")
def baseline():
    return {"upshift": sc.simulate_upshift(), "downshift": sc.simulate_downshift()}


# ---- Eq. 10 from the assembled model ---------------------------------------------------------
def _reduced(keep, merge):
    """Columns of q = T q_r: keep the listed paper DOFs, ``merge`` {dropped: kept} for a stuck
    clutch (its disk and flange turn together; Eq. 19)."""
    T = np.eye(6)[:, keep].copy()
    for dropped, kept in merge.items():
        T[dropped, keep.index(kept)] = 1.0
    return T


CASES = {
    # paper mode I (19a): both clutches slipping, q = [phi_m, phi_cd1, phi_cf1, phi_cd2, phi_cf2, phi_L]
    "I, both sliding": ((FORWARD, FORWARD), [0, 1, 2, 3, 4, 5], {}),
    "I, both open": ((FREE, FREE), [0, 1, 2, 3, 4, 5], {}),
    "I, opposite slip": ((BACKWARD, FORWARD), [0, 1, 2, 3, 4, 5], {}),
    # mode II (19b): clutch 1 locked, q_II = [phi_m, phi_cd1, phi_cd2, phi_cf2, phi_L]
    "II, low gear": ((STUCK, FREE), [0, 1, 3, 4, 5], {2: 1}),
    # mode III (19c): clutch 2 locked, q_III = [phi_m, phi_cf1, phi_cd1, phi_cd2, phi_L]
    "III, high gear": ((FREE, STUCK), [0, 2, 1, 3, 5], {4: 3}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_linearised_model_gives_eq_10(sim, case):
    """M, K, C of the assembled model equal the paper's Eq. 10 in the paper's coordinates.

    Sign convention: the paper writes phi_g2 = -n12 phi_m (Eq. 1, external mesh). The model's
    mesh ``IdealGear(ratio=-Z2/Z1)`` imposes phi_pinion = -(Z2/Z1) phi_bull, i.e. the same
    phi_bull = -n12 phi_m, and likewise phi_g4 = -n34 phi_g3, phi_g6 = -n56 phi_g5. So the model
    variables motor1.rotor.phi, cd1.phi, cf1.phi, cd2.phi, cf2.phi, load.phi *are* the paper's
    q without sign changes (the CSV's output speed -load.w is only a reporting sign). A locked
    clutch (modes II, III) ties its flange to its disk: q = T q_r, M_r = T^T M T, K_r = T^T K T.

    Reference: ``paper_matrices()``, Eq. 10 with the bull gear counted once,
    M11 = 2 (J_m + J_g1) + n12^2 J_g2 (Eq. 10a's 2 (J_m + J_g1 + n12^2 J_g2) doubles it: there are
    two motors and pinions but one bull gear); C = xi_s K (Eq. 10c)."""
    combo, keep, merge = CASES[case]
    M6, K6 = paper_matrices(P)
    T = _reduced(keep, merge)
    M_ref, K_ref = T.T @ M6 @ T, T.T @ K6 @ T
    mm = mechanical_matrices(sim, combo, [Q[k] for k in keep])
    np.testing.assert_allclose(mm.M, M_ref, rtol=1e-12, atol=1e-12 * np.abs(M_ref).max())
    np.testing.assert_allclose(mm.K, K_ref, rtol=1e-12, atol=1e-12 * np.abs(K_ref).max())
    np.testing.assert_allclose(mm.C, P["xi_s"] * K_ref, rtol=1e-12,
                               atol=1e-12 * P["xi_s"] * np.abs(K_ref).max())
    # the bull gear once, not twice
    m11 = 2 * (P["J_m"] + P["J_g1"]) + P["n12"] ** 2 * P["J_g2"]
    assert mm.M[0, 0] == pytest.approx(m11, rel=1e-13)
    assert mm.M[0, 0] < 2 * (P["J_m"] + P["J_g1"] + P["n12"] ** 2 * P["J_g2"]) * (1 - 0.2)
    # the dynamometer (tanh) and sliding clutches are generalized forces, not viscous damping
    assert "TanhDynamometer 'dyno'" in mm.nonlinear_dissipation
    sliding = {"clutch_low": combo[0], "clutch_high": combo[1]}
    for name, code in sliding.items():
        assert (f"Clutch '{name}'" in mm.nonlinear_dissipation) == (code in (FORWARD, BACKWARD))


def test_eq_10_stiffness_entries_by_hand(sim):
    """A few entries of Eq. 10b written out, with the model's shaft stiffnesses (GJ/L)."""
    mm = mechanical_matrices(sim, (FREE, FREE), Q)
    n12, n34, n56 = 16 / 63, 20 / 42, 21 / 41
    k1, k3, k4 = P["k_mc1"], P["k_sl"], P["k_c2L"]
    assert mm.K[0, 0] == pytest.approx(k1 * n12 ** 2, rel=1e-13)
    assert mm.K[0, 1] == pytest.approx(k1 * n12, rel=1e-13)      # + sign: phi_g2 = -n12 phi_m
    assert mm.K[2, 4] == pytest.approx(-k3 * n34 / n56, rel=1e-13)
    assert mm.K[4, 4] == pytest.approx(k4 + k3 / n56 ** 2, rel=1e-13)
    assert mm.M[5, 5] == pytest.approx(96.06 * 0.0070615518, rel=1e-8)   # J_L, oz-in-s^2


# ---- steady states ---------------------------------------------------------------------------
@pytest.mark.parametrize("V_d", [1.0, 0.1])
@pytest.mark.parametrize("gear, mode, ratio", [
    ("low", {"clutch_low": STUCK, "clutch_high": FREE}, LOW),
    ("high", {"clutch_low": FREE, "clutch_high": STUCK}, HIGH)])
def test_steady_state_kinematics_and_current(sim, gear, mode, ratio, V_d):
    """800 rpm at the motors -> 800 Z1/Z2 Z3/Z4 Z5/Z6 = 49.55 rpm (low), 800 Z1/Z2 = 203.17 rpm
    (high), whatever the dynamometer's tanh scaling V_d; per-motor current from the torque
    balance 2 k_t I = ratio T_Lset tanh(V_d Omega_L) (V_d = 0.1 s/rad makes tanh matter:
    0.48 in low gear, 0.97 in high gear; before a core fix of steady_state's convergence test,
    the high-gear case with V_d = 0.1 did not converge)."""
    params, p = scenarios.model_params(sim, {"V_d": V_d})
    V = {"low": (24.0, 0.0), "high": (0.0, 24.0)}[gear]
    params.update(V_low_0=V[0], V_high_0=V[1])
    ss = steady_state(sim, mode, 0.0, guess={"motor1.rotor.w": P["Omega_set"]}, params=params)
    out_rpm = -ss["load.w"] * RPM
    assert ss["motor1.rotor.w"] * RPM == pytest.approx(800.0, rel=1e-9)
    assert out_rpm == pytest.approx(800.0 * ratio, rel=1e-6)
    assert out_rpm / (ss["motor1.rotor.w"] * RPM) == pytest.approx(ratio, rel=1e-12)
    assert out_rpm == pytest.approx({"low": 49.55, "high": 203.17}[gear], abs=0.005)
    wL = ratio * P["Omega_set"]
    current = P["T_Lset"] * math.tanh(V_d * wL) * ratio / (2.0 * P["k_mt"])
    I1, I2 = ss["motor1.inductor.i"], ss["motor2.inductor.i"]
    assert I1 + I2 == pytest.approx(2 * current, rel=1e-9)
    # the split between the two motors is not fixed by the equilibrium: their speeds are rigidly
    # equal, so the difference of the two PID integrators is conserved; steady_state's min-norm
    # Gauss-Newton leaves it at a rounding level (~2e-7 relative)
    assert I1 == pytest.approx(current, rel=1e-6) and I2 == pytest.approx(current, rel=1e-6)
    if V_d == 1.0:
        assert current == pytest.approx({"low": 1.0725, "high": 4.3976}[gear], abs=5e-5)


# ---- energy ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["upshift", "downshift"])
def test_energy_balance(runs, name):
    """E_stored(t) - E_stored(0) = E_supplied(t) - E_dissipated(t) over the whole run.

    Tolerance: the supplied and dissipated energies are integrated by IDAS as extra states with
    local relative tolerance rtol; over a run their global error is a small multiple of rtol
    times the throughput (~5 kJ). We require 10 rtol = 1e-7 of the throughput (at the CLI's
    rtol = 1e-7 the residual is ~1e-8 of it; the issue asks for ~1e-6). A missing term would
    show: the coil magnetic energies alone are 1.5 J = 3e-4 of the throughput."""
    r = runs[name]
    S, Ein, Eout = r["energy.stored"], r["energy.supplied"], r["energy.dissipated"]
    throughput = max(np.max(np.abs(Ein)), np.max(np.abs(Eout)))
    assert throughput > 4e3                                    # J: 8 s at ~0.6 kW
    residual = (S - S[0]) - (Ein - Eout)
    assert np.max(np.abs(residual)) <= 10 * RTOL * throughput
    # the stored energy changes a lot (load kinetic energy x16), so the balance is not trivial
    assert abs(S[-1] - S[0]) > 100.0


@pytest.mark.parametrize("gear", ["low", "high"])
def test_stored_energy_at_the_steady_state_by_hand(sim, gear):
    """E = qd^T M qd / 2 (Eq. 4 with the bull gear once) + twist energy (Eq. 5, the torques are
    T_L ratios through the shafts) + L_m I^2 (two motors) + L_c i_c^2 / 2 (engaged coil)."""
    mode = {"low": {"clutch_low": STUCK, "clutch_high": FREE},
            "high": {"clutch_low": FREE, "clutch_high": STUCK}}[gear]
    params, _ = scenarios.model_params(sim, {})
    params.update({"low": dict(V_low_0=24.0, V_high_0=0.0), "high": dict(V_low_0=0.0, V_high_0=24.0)}[gear])
    ss = steady_state(sim, mode, 0.0, guess={"motor1.rotor.w": P["Omega_set"]}, params=params)
    M, _ = paper_matrices(P)
    wm = P["Omega_set"]
    n12, n34, n56 = P["n12"], P["n34"], P["n56"]
    wb = -n12 * wm                                         # bull gear, clutch disks
    wout = wb * (n34 * n56 if gear == "low" else 1.0)      # clutch 2 flange, load (Eq. 3)
    w1 = wout / (n34 * n56)                                # clutch 1 flange (low path)
    qd = np.array([wm, wb, w1, wb, wout, wout])
    TL = P["T_Lset"] * math.tanh(P["V_d"] * abs(wout))
    # torques in the shafts: output shaft T_L; low gear: T_L through gears 5-6 and the layshaft
    # (T_L n56), clutch 1 and the input shaft (T_L n34 n56); high gear: T_L in both input shafts
    tq = {"k_c2L": TL}
    if gear == "low":
        tq.update(k_sl=TL * n56, k_mc1=TL * n34 * n56)
    else:
        tq.update(k_mc1=TL, k_c1c2=TL)
    E = 0.5 * qd @ M @ qd + sum(0.5 * t ** 2 / P[k] for k, t in tq.items())
    I = TL * (LOW if gear == "low" else HIGH) / (2 * P["k_mt"])
    E += 2 * 0.5 * P["L_m"] * I ** 2 + 0.5 * P["L_c"] * P["I_cmax"] ** 2
    dae = sim.modes.dae(tuple(mode[e.name] for e in sim.modes.elements))
    V = np.array([ss[n] for n in sim.modes.var_names])
    x = dae.state_from_values(V)
    c = np.concatenate([sim.flat.parameter_values(params)[0],
                        sim.modes.hold_values(V, sim.flat.parameter_values(params)[0])])
    E_model = float(dae.fn("energy")(x, np.zeros(0), c, 0.0, 0.0)[0])
    assert E_model == pytest.approx(E, rel=1e-9)


# ---- scenarios -------------------------------------------------------------------------------
def _paper_modes(r):
    """Distinct consecutive paper modes (1-4) of a run."""
    seq = []
    for m in r["paper_mode"]:
        if not seq or seq[-1] != int(m):
            seq.append(int(m))
    return seq


def test_upshift_sequence_and_end_state(runs):
    """II -> I -> III: clutch_high free -> forward as its coil current starts (the shift begins;
    both clutches engaged, the motors work against the drag), clutch_low stuck -> backward
    when its capacity falls below the tie-up torque (inertia phase: the output accelerates),
    clutch_high forward -> stuck when the output reaches n12 times the motor speed."""
    r = runs["upshift"]
    assert r.complete and r.t_end == pytest.approx(8.0)
    ev = [(e.component, e.from_mode, e.to_mode) for e in r.events]
    assert ev == [("clutch_high", FREE, FORWARD), ("clutch_low", STUCK, BACKWARD),
                  ("clutch_high", FORWARD, STUCK)]
    t = [e.time for e in r.events]
    assert 3.0 < t[0] < 3.01 and 3.9 < t[1] < 4.05 and t[1] < t[2] < 6.0
    assert _paper_modes(r) == [2, 1, 3]
    assert r["clutch_high.mode"][-1] == STUCK and r["paper_mode"][-1] == 3
    pre = r.time < 3.0
    np.testing.assert_allclose(r["output_speed_rpm"][pre], 800 * LOW, rtol=1e-9)
    wm, wout = r["motor_speed_rpm"][-1], r["output_speed_rpm"][-1]
    assert wout == pytest.approx(HIGH * wm, rel=1e-6)         # rigid high-gear kinematics
    assert wout == pytest.approx(800 * HIGH, rel=5e-3)        # motor speed nearly recovered
    assert r["clutch_high.w_rel"][-1] == 0.0


def test_downshift_sequence_and_end_state(runs):
    """III -> (I <-> III)* -> I -> II: clutch_low free -> backward as its coil current starts,
    clutch_high sticks and slips repeatedly while its capacity falls (Stribeck stick-slip) and
    ends sliding forward, clutch_low locks: low gear. The output torque reverses and the motor
    current dips to near zero during the shift (paper Fig. 10)."""
    r = runs["downshift"]
    assert r.complete and r.t_end == pytest.approx(8.0)
    ev = [(e.component, e.from_mode, e.to_mode) for e in r.events]
    assert ev[0] == ("clutch_low", FREE, BACKWARD)
    assert ev[-1] == ("clutch_low", BACKWARD, STUCK)
    high = [x[1:] for x in ev[1:-1]]
    assert all(x[0] == "clutch_high" for x in ev[1:-1])
    assert len(high) >= 11 and len(high) % 2 == 1            # stick-slip, ending in a slip
    assert high == [(STUCK, FORWARD), (FORWARD, STUCK)] * (len(high) // 2) + [(STUCK, FORWARD)]
    seq = _paper_modes(r)
    assert seq[0] == 3 and seq[-2:] == [1, 2]
    assert set(seq[1:-1]) == {1, 3}
    assert r["paper_mode"][-1] == 2 and r["clutch_low.mode"][-1] == STUCK
    wm, wout = r["motor_speed_rpm"][-1], r["output_speed_rpm"][-1]
    assert wout == pytest.approx(LOW * wm, rel=1e-6)
    assert wout == pytest.approx(800 * LOW, rel=1e-2)
    shift = (r.time > 3.0) & (r.time < 4.0)
    assert r["output_torque_lbin"][shift].min() < 0 < r["output_torque_lbin"][0]
    assert r["motor_current_A"][shift].min() < 0.1 * r["motor_current_A"][0]


def test_downshift_starts_in_the_high_gear_steady_state(runs):
    """No start-up transient before the shift (as the upshift's low-gear start): over
    0 <= t < t_shift the high gear holds (paper mode III, no events), the output turns at
    800 Z1/Z2 = 203.17 rpm, the motors at 800 rpm, the output torque is the dynamometer's
    T_Lset tanh(V_d Omega_L) and the per-motor current the torque balance
    2 k_t I = (Z1/Z2) T_L; all constant to 1e-9."""
    r = runs["downshift"]
    pre = r.time < P["t_shift"]
    assert pre.sum() >= 3000 and r.time[pre][-1] > P["t_shift"] - 2e-3
    assert not [e for e in r.events if e.time < P["t_shift"]]
    assert np.all(r["paper_mode"][pre] == 3)
    assert np.all(r["clutch_high.mode"][pre] == STUCK) and np.all(r["clutch_low.mode"][pre] == FREE)
    assert np.all(r["v_clutch_high_V"][pre] == 24.0) and np.all(r["v_clutch_low_V"][pre] == 0.0)
    wL = HIGH * P["Omega_set"]
    TL = P["T_Lset"] * math.tanh(P["V_d"] * wL)
    current = HIGH * TL / (2.0 * P["k_mt"])
    lbin = 1.0 / (4.4482216152605 * 0.0254)
    np.testing.assert_allclose(r["output_speed_rpm"][pre], 800 * HIGH, rtol=1e-9)
    np.testing.assert_allclose(r["motor_speed_rpm"][pre], 800.0, rtol=1e-9)
    np.testing.assert_allclose(r["output_torque_lbin"][pre], TL * lbin, rtol=1e-9)
    # the two motors together carry the torque balance; the split between them is set only by
    # the start's min-norm solve (see test_steady_state_kinematics_and_current): 1e-6 each
    I1, I2 = r["motor_current_A"][pre], r["motor2.inductor.i"][pre]
    np.testing.assert_allclose(I1 + I2, 2.0 * current, rtol=1e-9)
    np.testing.assert_allclose(I1, current, rtol=1e-6)
    np.testing.assert_allclose(I2, current, rtol=1e-6)
    assert np.ptp(I1) <= 1e-9 * current and np.ptp(I2) <= 1e-9 * current
    # the coil of the engaged clutch carries its steady current, the other none
    np.testing.assert_allclose(r["coil_high.i"][pre], P["I_cmax"], rtol=1e-9)
    assert np.max(np.abs(r["coil_low.i"][pre])) <= 1e-12 * P["I_cmax"]


def test_cli_set_overrides_change_the_steady_state_as_physics_says(tmp_path, capsys):
    """``gearlib run chariot --scenario upshift --set T_Lset=400[lb.in] --set Omega_set=1000[rpm]``:
    the dynamometer setting of the paper's text (400 lb-in, instead of Table III's 360) and a
    1000 rpm set point. Before the shift (low gear) the output torque is 400 tanh(V_d Omega_L)
    lb-in, the output speed 1000 rpm times the low-gear ratio, the motor current the torque
    balance with the new load; the clutch voltages are unchanged."""
    out = str(tmp_path)
    assert cli_main(["run", "chariot", "--scenario", "upshift", "--set", "T_Lset=400[lb.in]",
                     "--set", "Omega_set=1000[rpm]", "--out", out]) == 0
    with open(os.path.join(out, "upshift.csv")) as fh:
        rows = list(csv.reader(fh))
    assert [h.split(" [")[0] for h in rows[0][:len(COLUMNS)]] == COLUMNS
    assert rows[0][3] == "output_speed_rpm [rpm]" and rows[0][7] == "paper_mode"
    data = np.array(rows[1:], dtype=float)
    col = {n.split(" [")[0]: data[:, k] for k, n in enumerate(rows[0])}
    pre = col["time_s"] < P["t_shift"]
    assert pre.sum() >= 3000
    wL = LOW * 1000.0 / RPM                        # rad/s at the output
    TL = 400.0 * math.tanh(P["V_d"] * wL)          # lb-in
    assert TL == pytest.approx(400.0, rel=1e-4) and TL < 400.0
    N_m = 4.4482216152605 * 0.0254                  # N.m per lb-in
    current = LOW * TL * N_m / (2.0 * P["k_mt"])
    np.testing.assert_allclose(col["output_torque_lbin"][pre], TL, rtol=1e-8)
    np.testing.assert_allclose(col["output_speed_rpm"][pre], 1000.0 * LOW, rtol=1e-9)
    np.testing.assert_allclose(col["motor_speed_rpm"][pre], 1000.0, rtol=1e-9)
    # per motor: the torque balance up to the split between the two motors (1e-6, see
    # test_steady_state_kinematics_and_current), constant to 1e-9
    np.testing.assert_allclose(col["motor_current_A"][pre], current, rtol=1e-6)
    assert np.ptp(col["motor_current_A"][pre]) <= 1e-9 * current
    assert np.all(col["paper_mode"][pre] == 2)
    assert col["v_clutch_low_V"][0] == 24.0 and col["v_clutch_high_V"][0] == 0.0
    # visibly different from the defaults (360 lb-in of Table III, 800 rpm)
    assert P["T_Lset"] / N_m == pytest.approx(360.0, rel=1e-12)
    assert col["output_torque_lbin"][0] - 360.0 > 39.9
    assert P["Omega_set"] * RPM == pytest.approx(800.0, rel=1e-12)


COLUMNS = ["time_s", "v_clutch_low_V", "v_clutch_high_V", "output_speed_rpm",
           "output_torque_lbin", "motor_current_A", "motor_speed_rpm", "paper_mode"]


@pytest.mark.parametrize("name, first, last", [("upshift", 2, 3), ("downshift", 3, 2)])
def test_cli_files(tmp_path, capsys, name, first, last):
    out = str(tmp_path)
    assert cli_main(["run", "chariot", "--scenario", name, "--out", out]) == 0
    with open(os.path.join(out, f"{name}.csv")) as fh:
        rows = list(csv.reader(fh))
    assert [h.split(" [")[0] for h in rows[0][:len(COLUMNS)]] == COLUMNS
    assert rows[0][3] == "output_speed_rpm [rpm]" and rows[0][7] == "paper_mode"
    data = np.array(rows[1:], dtype=float)
    t = data[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(8.0)
    assert np.all(np.diff(t) >= 0) and np.max(np.diff(t)) <= 1e-3 * (1 + 1e-9)
    with open(os.path.join(out, f"{name}_events.csv")) as fh:
        events = list(csv.DictReader(fh))
    assert events and all(float(e["time_s"]) in set(t.tolist()) for e in events)
    mode = data[:, COLUMNS.index("paper_mode")]
    assert set(np.unique(mode)) <= {1.0, 2.0, 3.0, 4.0}
    assert mode[0] == first and mode[-1] == last
    v_low, v_high = data[:, 1], data[:, 2]
    on, off = (v_high, v_low) if name == "upshift" else (v_low, v_high)
    assert off[0] == 24.0 and off[-1] == 0.0 and on[0] == 0.0 and on[-1] == 24.0
    mid = np.argmin(np.abs(t - 3.5))
    assert on[mid] == pytest.approx(12.0, abs=0.03) and off[mid] == pytest.approx(12.0, abs=0.03)
    assert os.path.getsize(os.path.join(out, f"{name}.png")) > 10_000


# ---- the SciPy baseline ----------------------------------------------------------------------
@pytest.mark.parametrize("name", ["upshift", "downshift"])
def test_agrees_with_the_scipy_baseline(runs, baseline, name):
    """Same switches (component, from, to) at the same instants within 1e-4 s, output speed at
    8 s within 1e-3 rpm. The largest difference (~9e-5 s) is the first, engaging event: there
    f_n ~ t^4 crosses an event threshold of 2e-10 of the nominal force, which the two codes
    scale differently (2500 N vs 2410 N) and locate to within their invariant tolerances."""
    g, b = runs[name], baseline[name]
    names = {1: "clutch_low", 2: "clutch_high"}
    code = {"free": FREE, "forward": FORWARD, "backward": BACKWARD, "stuck": STUCK}
    assert len(g.events) == b.n_switches
    assert [(e.component, e.from_mode, e.to_mode) for e in g.events] == \
        [(names[c], code[f], code[to]) for _, c, f, to in b.events]
    assert max(abs(e.time - be[0]) for e, be in zip(g.events, b.events, strict=True)) < 1e-4
    assert g["output_speed_rpm"][-1] == pytest.approx(b.output_speed_rpm[-1], abs=1e-3)


# ---- metrics on closed forms ------------------------------------------------------------------
def test_metrics_on_a_first_order_step():
    """y = 1 + (3 - 1)(1 - exp(-(t - 1)/tau)) from t = 1: leaves the 1 % band (|dy| > 0.01) at
    t = 1 - tau ln(1 - 0.005); enters the 2 % band of 3 (|y - 3| <= 0.06) at 1 + tau ln(2/0.06)."""
    tau = 0.4
    t = np.linspace(0.0, 5.0, 500001)
    y = np.where(t < 1.0, 1.0, 1.0 + 2.0 * (1.0 - np.exp(-(t - 1.0) / tau)))
    assert metrics.response_time(t, y, 0.5) == pytest.approx(1 - tau * math.log(1 - 0.005), abs=1e-7)
    assert metrics.response_time(t, y, 0.5, direction=-1) is None
    assert metrics.settling_time(t, y, 0.02, final=3.0) == pytest.approx(
        1 + tau * math.log(2 / 0.06), abs=1e-7)
    assert metrics.overshoot(t, y, 1.0, 3.0) == 0.0
    assert metrics.settling_time(t, y, 0.02, final=4.0) is None


def test_metrics_on_a_damped_oscillation():
    """y = 1 - exp(-z w t)(cos wd t + z/sqrt(1-z^2) sin wd t): overshoot exp(-pi z/sqrt(1-z^2)),
    first peak at pi/wd; a sign change of y - 1 first at the root of the bracket."""
    z, w = 0.2, 10.0
    wd = w * math.sqrt(1 - z ** 2)
    t = np.linspace(0.0, 6.0, 600001)
    y = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / math.sqrt(1 - z ** 2) * np.sin(wd * t))
    assert metrics.overshoot(t, y, 0.0, 1.0) == pytest.approx(
        math.exp(-math.pi * z / math.sqrt(1 - z ** 2)), rel=1e-8)
    tp, yp = metrics.extremum(t, y, 0.0, 1.0, "max")
    assert tp == pytest.approx(math.pi / wd, abs=1e-5)
    t0 = metrics.first_crossing(t, y - 1.0, 0.0, 0.01, None)
    assert t0 == pytest.approx((math.pi - math.atan(math.sqrt(1 - z ** 2) / z)) / wd, abs=1e-7)


def test_shift_metrics_of_the_scenarios(runs):
    """The table quantities of docs/validation.md: physical orderings that must hold."""
    up = metrics.shift_metrics(runs["upshift"], "upshift")
    down = metrics.shift_metrics(runs["downshift"], "downshift")
    assert 3.0 < up["current_responds_s"] < up["output_responds_s"] < up["output_moves_to_new_gear_s"]
    assert up["output_moves_to_new_gear_s"] < up["lock_s"] < up["output_settles_s"] < 8.0
    assert up["torque_sign_change_s"] is None and up["n_switches"] == 3
    assert 3.0 < down["output_responds_s"] < down["lock_s"] < down["output_within_10pct_s"]
    assert down["torque_sign_change_s"] is not None and down["torque_min_lbin"] < 0
    assert down["current_min_A"] < 0.1 * 4.3976
    assert set(up) == set(down) == set(metrics.METRICS)
