"""The hand-written SciPy baseline (benchmarks/scipy_chariot.py): steady states, the upshift and
downshift end states, Radau/BDF agreement. Set GEARLIB_SLOW=1 for the long BDF downshift check."""
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))   # the benchmarks package

from benchmarks import scipy_chariot as sc                          # noqa: E402
from gearlib.systems.chariot.parameters import chariot_parameters, paper_matrices  # noqa: E402

P = chariot_parameters()
RPM = 60 / (2 * math.pi)
LOW = P["n12"] * P["n34"] * P["n56"]
HIGH = P["n12"]
slow = pytest.mark.skipif(not os.environ.get("GEARLIB_SLOW"), reason="slow; set GEARLIB_SLOW=1")


@pytest.fixture(scope="module")
def upshift():
    return sc.simulate_upshift()


@pytest.fixture(scope="module")
def downshift():
    return sc.simulate_downshift()


def test_stiffness_from_twists_is_eq_10b():
    gb = sc.Gearbox()
    M, K = paper_matrices(P)
    assert np.allclose(gb.K, K, rtol=1e-14, atol=1e-9)
    assert np.allclose(gb.M, np.diag(M), rtol=1e-14)


@pytest.mark.parametrize("combo, ratio, V", [((sc.STUCK, sc.FREE), LOW, (24.0, 0.0)),
                                             ((sc.FREE, sc.STUCK), HIGH, (0.0, 24.0))])
def test_steady_state(combo, ratio, V):
    gb = sc.Gearbox()
    sim = sc.Simulation(gb)
    full = sim.steady_state(combo, np.array(V))
    qd = full[4:10]
    assert qd[0] == pytest.approx(P["Omega_set"], rel=1e-14)
    assert -qd[5] == pytest.approx(ratio * P["Omega_set"], rel=1e-12)       # tooth counts
    assert -qd[5] * RPM == pytest.approx(49.55 if ratio == LOW else 203.17, abs=0.005)
    TL = P["T_Lset"] * math.tanh(P["V_d"] * ratio * P["Omega_set"])
    assert full[10] == pytest.approx(TL * ratio / (2 * P["k_mt"]), rel=1e-10)  # per-motor current
    assert gb.k[3] * full[3] == pytest.approx(TL, rel=1e-10)                  # output shaft torque
    m = sim._mode(combo)
    ydot = m.rhs(0.0, gb.to_mode(combo, full))
    assert np.max(np.abs(ydot)) < 1e-9
    assert not sim.bad(combo, 0.0, full)                                      # consistent mode


def test_upshift(upshift):
    r = upshift
    assert r.steady_drift < 1e-10                       # nothing moves before the shift
    pre = r.time < 3.0
    assert np.allclose(r.output_speed_rpm[pre], 800 * LOW, rtol=1e-9)
    assert np.allclose(r.motor_current_A[pre], r.motor_current_A[0], rtol=1e-9)
    assert r.mode[-1] == 3 and r.final_combo[1] == sc.STUCK                   # high gear (III)
    assert r.time[-1] == pytest.approx(8.0)
    assert r.output_speed_rpm[-1] == pytest.approx(203.17, abs=0.5)
    assert [(c, a, b) for _, c, a, b in r.events] == [
        (2, "free", "forward"), (1, "stuck", "backward"), (2, "forward", "stuck")]
    assert 3.0 < r.events[0][0] < 3.01 and 3.9 < r.events[1][0] < 4.05 and r.events[2][0] < 6.0
    assert r.max_abs_pid_voltage < P["V_m_max"]         # the +-300 V limit never acts
    assert np.all(np.diff(r.time) >= 0)


def test_downshift(downshift):
    r = downshift
    assert r.steady_drift < 1e-10
    assert r.mode[0] == 3 and r.mode[-1] == 2 and r.final_combo[0] == sc.STUCK  # low gear (II)
    assert r.output_speed_rpm[-1] == pytest.approx(49.55, abs=0.5)
    shift = (r.time > 3.0) & (r.time < 4.0)
    assert r.output_torque_lbin[shift].min() < 0 < r.output_torque_lbin[0]      # sign change
    assert r.motor_current_A[shift].min() < 0.25 * r.motor_current_A[0]        # current dip
    assert r.events[0][1:] == (1, "free", "backward")
    assert r.n_switches > 20                           # stick-slip of clutch 2 before clutch 1 locks
    assert r.max_abs_pid_voltage < P["V_m_max"]


def _agree(a, b):
    assert a.n_switches == b.n_switches
    assert [e[1:] for e in a.events] == [e[1:] for e in b.events]
    assert max(abs(x[0] - y[0]) for x, y in zip(a.events, b.events, strict=True)) < 1e-4
    assert a.output_speed_rpm[-1] == pytest.approx(b.output_speed_rpm[-1], abs=1e-3)


def test_bdf_agrees_with_radau_upshift(upshift):
    _agree(sc.simulate_upshift(method="BDF"), upshift)


@slow
def test_bdf_agrees_with_radau_downshift(downshift):
    _agree(sc.simulate_downshift(method="BDF"), downshift)
