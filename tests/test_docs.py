"""The documentation's code runs as written and does what the pages say.

Each tutorial's Python blocks are executed in order, in one namespace and in an empty working
folder, and the physics they claim is checked (closed forms, conservation, the numbers the
pages quote); the command lines of the pages parse with gearlib's own parser, and the
sensitivity command runs and prints what its page shows."""
import json
import pathlib
import re
import shlex
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
TUTORIALS = ["compose", "writing-a-component", "sensitivities", "optimise", "calibrate", "sweeps"]


def blocks(page, lang):
    return re.findall(rf"```{lang}\n(.*?)```", (DOCS / page).read_text(), re.S)


def run_page(page, where, monkeypatch):
    """Execute the page's Python blocks in order in one namespace, in the folder ``where``."""
    monkeypatch.chdir(where)
    code = "\n".join(blocks(page, "python"))
    scope = {"__name__": "docs_" + pathlib.Path(page).stem.replace("-", "_")}
    exec(compile(code, str(DOCS / page), "exec"), scope)
    return scope


def text_lines(page):
    """Lines of the page's ``text`` blocks (what the page says a command or block prints)."""
    return [ln for b in blocks(page, "text") for ln in b.splitlines() if ln.strip()]


def test_every_tutorial_is_in_the_site_and_has_code():
    nav = (ROOT / "mkdocs.yml").read_text()
    for name in TUTORIALS:
        assert f"tutorials/{name}.md" in nav, name
        assert blocks(f"tutorials/{name}.md", "python"), name


def test_the_freewheel_example_of_writing_a_component(tmp_path, monkeypatch):
    """Locked, both inertias accelerate at T / (J1 + J2) = 2 rad/s2; from t = 1 s the drive
    reverses, the load overruns at 2 rad/s and the drive shaft decelerates at 4 / 0.5."""
    res = run_page("tutorials/writing-a-component.md", tmp_path, monkeypatch)["res"]
    t, w1, w2 = res.time, res["J1.w"], res["J2.w"]
    locked, overrun = t < 1.0 - 1e-9, t > 1.0 + 1e-9
    np.testing.assert_allclose(w1[locked], 2.0 * t[locked], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(w2[locked], 2.0 * t[locked], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(w2[overrun], 2.0, rtol=1e-6)
    np.testing.assert_allclose(w1[overrun], 2.0 - 8.0 * (t[overrun] - 1.0), rtol=1e-6, atol=1e-6)
    assert [(round(e.time, 9), e.to_mode) for e in res.events if e.component == "fw"] == [(1.0, 1)]
    assert res["fw.mode"][0] == 0


def test_compose_a_drivetrain(tmp_path, monkeypatch, capsys):
    """The launch: the clutch slides backward from 0.1 s and locks; the angular momentum seen
    from the motor shaft stays J_motor w0 = 3 N.m.s; after the lock the speeds oscillate about
    the common speed J_motor w0 / (J_motor + J_disk + J_load / 16); a stronger clutch locks
    sooner; the plot is written."""
    s = run_page("tutorials/compose.md", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    res, J_load = s["res"], s["J_load"].to("kg.m2")
    assert [(e.component, e.from_mode, e.to_mode) for e in res.events] == \
        [("clutch", 2, -1), ("clutch", -1, 0)]
    assert res.events[0].time == pytest.approx(0.1, abs=1e-9)
    L = 0.02 * res["motor.w"] + 0.005 * res["disk.w"] + J_load * res["load.w"] / 4.0
    np.testing.assert_allclose(L, 3.0, rtol=1e-6)
    w = 3.0 / (0.025 + J_load / 16.0)
    after = res.time > s["t_lock"] + 1e-9
    np.testing.assert_allclose(res["motor.w"][after], res["disk.w"][after], rtol=1e-9)
    assert np.mean(res["motor.w"][after]) == pytest.approx(w, rel=2e-3)
    assert res.final("load.w") == pytest.approx(w / 4.0, rel=1e-2)
    assert s["firm"].event_times("clutch", to_mode=0)[0] < s["t_lock"]
    assert (tmp_path / "launch.png").stat().st_size > 0
    for line in text_lines("tutorials/compose.md"):   # the event lines the page quotes
        assert line in out, line
    assert f"common speed {w:.1f} rad/s" in out
    assert "44.5 rad/s" in (DOCS / "tutorials/compose.md").read_text()


def test_sensitivities(tmp_path, monkeypatch, capsys):
    """Lock-up with constant friction T = 5 N.m: t_lock = 0.5 + w0 J1 J2 / (T (J1 + J2)),
    w_end = J1 w0 / (J1 + J2), their derivatives in closed form, forward and adjoint alike;
    the Chariot's lock comes later with a heavier load."""
    s = run_page("tutorials/sensitivities.md", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    J1, J2, w0, T, mu = 1.0, 2.0, 10.0, 5.0, 0.5
    d, adj, outputs = s["d"], s["adj"], s["outputs"]
    speed, lock = d[outputs[0].name], d[outputs[1].name]
    t_slip = w0 * J1 * J2 / (T * (J1 + J2))
    assert lock["value"] == pytest.approx(0.5 + t_slip, rel=1e-8)
    assert lock["d"]["c.mu_k"] == pytest.approx(-t_slip / mu, rel=1e-6)
    assert lock["d"]["press.start_time"] == pytest.approx(1.0, rel=1e-6)
    assert lock["d"]["J2.J"] == pytest.approx(w0 * J1 ** 2 / (T * (J1 + J2) ** 2), rel=1e-6)
    assert speed["value"] == pytest.approx(J1 * w0 / (J1 + J2), rel=1e-8)
    assert speed["d"]["J2.J"] == pytest.approx(-J1 * w0 / (J1 + J2) ** 2, rel=1e-6)
    assert abs(speed["d"]["c.mu_k"]) < 1e-8
    for name, r in adj.items():
        for k, v in r["d"].items():
            assert v == pytest.approx(d[name]["d"][k], rel=1e-6, abs=1e-8), (name, k)
    chariot = s["lock"]
    assert chariot["value"] == pytest.approx(5.450, abs=1e-3) and chariot["d"]["T_Lset"] > 0
    quoted = text_lines("tutorials/sensitivities.md")
    for line in quoted[:2]:   # the two lines the first Python block prints
        assert line in out, line


def test_the_sensitivity_command_of_the_page_runs_and_prints_what_the_page_says(tmp_path):
    line = next(ln for b in blocks("tutorials/sensitivities.md", "sh") for ln in b.splitlines()
                if ln.startswith("gearlib sensitivity"))
    args = shlex.split(line)
    proc = subprocess.run([sys.executable, "-m", "gearlib.cli", *args[1:]], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    page = text_lines("tutorials/sensitivities.md")
    printed = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    start = page.index(printed[0])
    for got, want in zip(printed, page[start:start + len(printed)], strict=True):
        if "=" in want:   # values to the 6 digits the page shows
            name, v = want.rsplit("=", 1)
            assert got.rsplit("=", 1)[0] == name
            assert float(got.rsplit("=", 1)[1]) == pytest.approx(float(v), rel=1e-5), want
        else:
            assert got == want
    doc = json.loads((tmp_path / "d.json").read_text())
    assert doc["of"]["event:clutch_high@3:8=0"]["d"]["h_eff"] > 0


def test_optimise_your_own_problem(tmp_path, monkeypatch, capsys):
    """The smallest normal force that locks by 1.5 s: press at the earliest time (0.2 s), slip
    closed in 1.3 s at T (1/J1 + 1/J2), fn_max = T / (mu_k cgeo) = 10 / (1.5 x 1.3) / 0.5."""
    s = run_page("tutorials/optimise.md", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    opt = s["opt"]
    assert opt.x[1] == pytest.approx(0.2, abs=1e-5)
    assert opt.x[0] == pytest.approx(10.0 / (1.5 * 1.3) / 0.5, rel=1e-4)
    assert opt.g[0] == pytest.approx(1.5, abs=1e-6)
    assert "Solve_Succeeded [10.2564, 0.2] 1.5" in out


def test_calibrate(tmp_path, monkeypatch, capsys):
    """A wider gap makes both upshift timings later, the settle time about ten times more; the
    fit narrows the gap and lowers the sum of squares; the page quotes the printed lines."""
    s = run_page("tutorials/calibrate.md", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    jac, report = s["jac"], s["report"]
    assert jac[0, 0] > 0 and jac[1, 0] > 5 * jac[0, 0]
    h = report["parameters"]["h_eff"]
    assert h["fitted"] < h["nominal"] and h["plausible"]
    assert report["chi2"] < report["history"][0][1]
    for line in text_lines("tutorials/calibrate.md"):
        if line.startswith("output_"):
            assert line in out, line


def test_sweeps(tmp_path, monkeypatch, capsys):
    """The grid's lock times and gradients are the closed form t_l = w0 J1 J2 / ((J1 + J2) T),
    dt_l/dmu_k = -t_l / mu_k; the heat's gradient w.r.t. mu_k is zero; the DGSM measure is the
    mean square of the gradient column; the page quotes what the blocks print."""
    pytest.importorskip("distributed")
    s = run_page("tutorials/sweeps.md", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    t = s["table"]
    t_l = 10.0 * t["J2.J"] / ((1.0 + t["J2.J"]) * 10.0 * t["c.mu_k"])
    assert t["event:c@0:2=0"].to_numpy() == pytest.approx(t_l.to_numpy(), abs=1e-7)
    assert t["d(event:c@0:2=0)/d(c.mu_k)"].to_numpy() == pytest.approx(
        (-t_l / t["c.mu_k"]).to_numpy(), rel=1e-6)
    assert np.abs(t["d(int:c.tau*c.w_rel@0:2)/d(c.mu_k)"]).max() < 1e-9
    mc, dgsm = s["mc"], s["dgsm"].set_index("input")
    assert dgsm.loc["c.mu_k", "nu"] == pytest.approx(
        np.mean(mc["d(event:c@0:2=0)/d(c.mu_k)"] ** 2), rel=1e-12)
    for block in blocks("tutorials/sweeps.md", "text")[:2]:  # what the Python blocks print
        for line in block.splitlines():
            assert line in out, line


def test_the_sweep_command_of_the_page_prints_and_measures_what_the_page_says(tmp_path):
    """The Chariot sweep over the load: the heats and settle times the page quotes."""
    pytest.importorskip("distributed")
    import pandas as pd
    line = next(ln for b in blocks("tutorials/sweeps.md", "sh") for ln in b.splitlines()
                if ln.startswith("gearlib sweep"))
    p = subprocess.run([sys.executable, "-m", "gearlib.cli", *shlex.split(line)[1:]],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == text_lines("tutorials/sweeps.md")[-1]
    df = pd.read_csv(tmp_path / "sweep" / "sweep.csv")
    page = (DOCS / "tutorials/sweeps.md").read_text()
    for heat, settle in zip(df["clutch_heat_J"], df["output_settles_s"], strict=True):
        assert f"{heat:.0f} J" in page and f"{settle:.2f} s" in page


def test_getting_started(tmp_path, monkeypatch, capsys):
    """The Chariot upshift in Python: three switches, the high clutch locks at 5.450 s, the
    output at 8 s is 202.92 rpm, below the kinematic 800 x 16/63 rpm; the page's quick start is
    the README's."""
    s = run_page("getting-started.md", tmp_path, monkeypatch)
    res = s["res"]
    assert [(e.component, e.to_mode) for e in res.events] == \
        [("clutch_high", 1), ("clutch_low", -1), ("clutch_high", 0)]
    assert s["lock"] == pytest.approx(5.450, abs=5e-4)
    assert s["speed"] == pytest.approx(202.92, abs=5e-3) and s["speed"] < 800 * 16 / 63
    readme = re.search(r"## Quick start.*?```sh\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert blocks("getting-started.md", "sh")[0] == readme.group(1)


def test_the_command_lines_of_the_pages_parse():
    """Every ``gearlib ...`` line of the site's pages is a valid command line."""
    from gearlib.cli import build_parser
    parser = build_parser()
    pages = sorted(DOCS.rglob("*.md"))
    lines = [ln.strip() for p in pages for b in re.findall(r"```sh\n(.*?)```", p.read_text(), re.S)
             for ln in b.replace("\\\n", " ").splitlines() if ln.strip().startswith("gearlib ")]
    assert len(lines) >= 5
    for ln in lines:
        args = shlex.split(ln.split(" #")[0])
        parser.parse_args(args[1:])


# ---- the component reference: one docstring layout -------------------------------------------
COMPONENT_MODULES = ["rotational", "sources", "friction", "lossy_gear", "backlash",
                     "translational", "thermal", "electrical", "actuators", "loads", "blocks",
                     "math_blocks", "tables"]


def _component_classes():
    import importlib
    import inspect

    from gearlib import Component
    for name in COMPONENT_MODULES:
        mod = importlib.import_module(f"gearlib.components.{name}")
        for cls_name in mod.__all__:
            cls = getattr(mod, cls_name)
            if inspect.isclass(cls) and issubclass(cls, Component) and cls.__module__ == mod.__name__:
                yield f"{name}.{cls_name}", cls


def _sections(doc):
    """{title: [(name or None, text)]} of a Google-style docstring's sections."""
    out, title = {}, None
    for line in doc.splitlines():
        m = re.match(r"^(Parameters|Ports|Modes):$", line)
        if m:
            title = m.group(1)
            out[title] = []
        elif title and line.startswith("    ") and not line.startswith("        "):
            item = re.match(r"^    (?:(\w+): |- )(.*)$", line)
            assert item, (title, line)
            out[title].append([item.group(1), item.group(2)])
        elif title and line.startswith("        "):
            out[title][-1][1] += " " + line.strip()
        elif title and line.strip():
            raise AssertionError(f"text after the {title} section: {line!r}")
    return out


@pytest.mark.parametrize("where,cls", list(_component_classes()),
                         ids=lambda x: x if isinstance(x, str) else "")
def test_component_docstrings_follow_one_layout(where, cls):
    """A summary line, the equations, then ``Parameters`` (every parameter and option, with its
    unit and default as declared), ``Ports`` (every port) and ``Modes`` (where the class has
    modes), in that order and nothing after them."""
    import inspect

    from gearlib.connectors import ConnectorSpec
    from gearlib.symbolic import REQUIRED, OptionSpec, ParameterSpec
    doc = inspect.cleandoc(cls.__dict__.get("__doc__") or "")
    assert doc and doc.splitlines()[0].strip(), f"{where}: no summary line"
    sections = _sections(doc)
    order = [t for t in ("Parameters", "Ports", "Modes") if t in sections]
    assert [t for t in re.findall(r"^(Parameters|Ports|Modes):$", doc, re.M)] == order, where
    decl = cls._declarations
    params = {k: s for k, s in decl.items() if isinstance(s, (ParameterSpec, OptionSpec))}
    listed = {name: text for name, text in sections.get("Parameters", [])}
    assert set(listed) == set(params), (where, set(params) ^ set(listed))
    for k, spec in params.items():
        text = listed[k]
        if isinstance(spec, ParameterSpec):
            assert f"Unit `{spec.unit}`" in text, (where, k, text)
            want = ("required" if spec.default is REQUIRED else "default: not given"
                    if spec.default is None else f"default `{spec.default!r}`")
        else:
            assert "uild-time option" in text, (where, k, text)
            want = "required" if spec.default is REQUIRED else f"default `{spec.default!r}`"
        assert want in text, (where, k, text, want)
    ports = [k for k, s in decl.items() if isinstance(s, ConnectorSpec)]
    port_text = " ".join(text for _, text in sections.get("Ports", []))
    for k in ports:
        assert f"`{k}`" in port_text, (where, k)
    has_modes = any("modes" in c.__dict__ for c in cls.__mro__[:-1] if c.__name__ != "Component")
    assert ("Modes" in sections) == (has_modes or where == "lossy_gear.Gearbox"), where
