"""Calibration of the Chariot model to shift timings: exact metric Jacobians against central
differences, and recovery of known parameters from timings the model itself generated."""
import dataclasses

import numpy as np
import pytest

from gearlib.errors import GearlibError
from gearlib.systems.chariot.calibrate import PAPER_TARGETS, Calibration, Target, fit, markdown

UPSHIFT = [Target("upshift", m, 0.0, "synthetic") for m in
           ("output_responds_s", "output_moves_to_new_gear_s", "output_within_10pct_s",
            "output_settles_s")]
NAMES = ("h_eff", "kI")


@pytest.fixture(scope="module")
def cal():
    return Calibration(targets=UPSHIFT, params=NAMES, rtol=1e-8)


def test_metric_jacobian_matches_central_differences():
    cal = Calibration(targets=UPSHIFT, params=NAMES, rtol=1e-9)
    p = cal.nominal()
    m, J = cal.evaluate(p)
    # the crossings are the metrics of the validation table (metrics.shift_metrics, on samples)
    np.testing.assert_allclose(m, cal.sampled, atol=1e-5)
    # relative steps per parameter and metric (order of UPSHIFT), at rtol 1e-9: the settle times
    # are strongly curved in h_eff (their last band crossing is near an oscillation peak:
    # differences at 1e-4 carry 0.2 % truncation error, 1e-5 converges), while the response
    # times move so little with h_eff and kI that smaller steps drown in the crossings'
    # integration error (~1e-9 s here; at rtol 1e-8 the differences of kI's at steps 1e-3 to
    # 1e-2 scatter by up to 7e-3)
    steps = {"h_eff": (1e-4, 1e-4, 1e-5, 1e-5), "kI": (2e-3, 2e-3, 2e-3, 2e-3)}
    for j, name in enumerate(NAMES):
        fd = {}
        for rel in set(steps[name]):
            h = rel * p[j]
            up, dn = p.copy(), p.copy()
            up[j] += h
            dn[j] -= h
            fd[rel] = (cal.evaluate(up, False)[0] - cal.evaluate(dn, False)[0]) / (2 * h)
        for i, rel in enumerate(steps[name]):
            assert J[i, j] == pytest.approx(fd[rel][i], rel=1e-3), (name, UPSHIFT[i].metric)


def test_calibration_recovers_known_parameters_from_synthetic_timings(cal):
    p_true = cal.nominal() * np.array([1.03, 1.2])
    m_true, _ = cal.evaluate(p_true, jacobian=False)
    synthetic = Calibration.__new__(Calibration)
    synthetic.__dict__.update(cal.__dict__)
    synthetic.targets = tuple(dataclasses.replace(t, value=float(v))
                              for t, v in zip(UPSHIFT, m_true, strict=True))
    synthetic.evaluations = 0
    # the timings at rtol 1e-8 resolve the parameters to ~1e-6: the fit stops at a sum of
    # squares of 1.5e-12 (timing residuals up to 1e-7 s) with kI 1e-6 off the truth, where the
    # next step no longer reduces the residual; xtol is set above that floor
    rep = fit(synthetic, xtol=1e-5, log=None)
    for name, truth in zip(NAMES, p_true, strict=True):
        d = rep["parameters"][name]
        assert d["fitted"] == pytest.approx(truth, rel=1e-4), name
        assert d["plausible"] and d["rel_std"] is not None and d["rel_std"] > 0
    assert all(abs(t["residual"]) < 1e-6 for t in rep["targets"])
    assert rep["dof"] == 2 and rep["rank"] == 2 and rep["status"] == "converged"
    # the uncalibrated metrics were really off the synthetic targets
    assert max(abs(t["uncalibrated"] - t["target"]) for t in rep["targets"]) > 0.05
    table = markdown(rep)
    assert "| `h_eff` |" in table and "| upshift | `output_settles_s` |" in table


def test_calibration_rejects_unknown_parameters_and_metrics():
    with pytest.raises(GearlibError, match="'h_gap' is not a parameter of the Chariot model"):
        Calibration(targets=PAPER_TARGETS[:1], params=["h_gap"])
    with pytest.raises(GearlibError, match="'current_min_A' is not a crossing time"):
        Calibration(targets=[Target("upshift", "current_min_A", 1.0, "x")], params=["kp"])
