"""Smoke test of the benchmark suite (``python -m benchmarks --quick``): it runs end to end on tiny
sizes and writes well-formed records. No timing assertions (the machines are shared and noisy)."""
import json
import math
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "results.json"
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    p = subprocess.run([sys.executable, "-m", "benchmarks", "--quick", "--quiet", "--out", str(out)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(out.read_text()), p.stdout


def test_records_are_well_formed(quick):
    records, _ = quick
    assert isinstance(records, list) and records
    for r in records:
        assert {"case", "metric", "value", "unit"} <= set(r), r
        assert isinstance(r["case"], str) and isinstance(r["metric"], str)
        assert isinstance(r["unit"], str)
        v = r["value"]
        assert v is None or isinstance(v, (bool, int, float, str)), r
        if isinstance(v, float):
            assert math.isfinite(v), r
        if "spread" in r and r["spread"] is not None:
            lo, hi = r["spread"]
            assert r["n"] >= 1 and lo <= r["value"] <= hi, r
        if "met" in r:
            assert "target" in r and r["met"] in (True, False, None), r
    keys = [(r["case"], r["metric"]) for r in records]
    assert len(keys) == len(set(keys)), "duplicate (case, metric)"


def test_the_cases_are_there(quick):
    records, table = quick
    got = {(r["case"], r["metric"]): r for r in records}
    for key in [("chariot_upshift", "wall_s"), ("chariot_upshift", "realtime_factor"),
                ("chariot_upshift", "gearlib_vs_scipy_radau_agree"),
                ("chariot_upshift", "gearlib_vs_scipy_bdf_max_switch_dt"),
                ("chariot_upshift", "speedup_vs_best_scipy"),
                ("chariot_upshift", "idas_steps"), ("chariot_upshift", "idas_share"),
                ("chariot_upshift", "ttfr_s"), ("chariot_upshift", "ttfr_process_s"),
                ("sens_upshift_rtol1e-07", "plain_s"), ("sens_upshift_rtol1e-07", "forward5_x_plain"),
                ("sens_upshift_rtol1e-07", "adjoint20_x_plain"),
                ("sens_upshift_rtol1e-07", "forward_vs_adjoint_scaled_diff"),
                ("scaling_N10", "build_s"), ("scaling_N10", "sim_s"), ("scaling_N10", "idas_steps"),
                ("output_two_inertias_10s", "peak_rss_mb"), ("output_two_inertias_10s", "csv_x_sim"),
                ("output_stiff_shaft_1s", "samples"),
                ("meta", "git_commit")]:
        assert key in got, key
    assert isinstance(got[("chariot_upshift", "gearlib_vs_scipy_radau_agree")]["value"], bool)
    # a median carries its spread and repetition count
    w = got[("chariot_upshift", "wall_s")]
    assert w["n"] == 1 and len(w["spread"]) == 2 and w["unit"] == "s"
    # the markdown table has a header and one row per record
    lines = [ln for ln in table.splitlines() if ln.startswith("|")]
    assert lines[0].startswith("| case | metric | value") and len(lines) == len(records) + 2


def test_exponent_fit():
    sys.path.insert(0, ROOT)
    from benchmarks.harness import fit_exponent
    e, resid = fit_exponent([10, 100, 1000], [2.0, 20.0, 200.0])
    assert e == pytest.approx(1.0) and resid < 1e-12
    e, _ = fit_exponent([10, 20], [1.0, 4.0])
    assert e == pytest.approx(2.0)


def test_report_renders_the_targets(quick, tmp_path, capsys):
    """``python -m benchmarks.report`` turns a run's records into the targets table."""
    records, _ = quick
    path = tmp_path / "results.json"
    path.write_text(json.dumps(records))
    sys.path.insert(0, ROOT)
    from benchmarks.report import main
    assert main([str(path)]) == 0
    out = capsys.readouterr().out
    with_target = [r for r in records if "target" in r]
    assert with_target and "## Targets" in out
    for r in with_target:
        assert f"| {r['case']} | {r['metric']} | {r['target']} |" in out
