"""A sweep's figures and global sensitivity tables, written beside its table.

- ``scatter.png``: every metric (rows) against every input (columns), the successful runs;
- ``histograms.png`` (sampled designs): the distribution of every metric;
- ``sobol.csv`` and ``sobol.png`` (``design="sobol"``): first-order and total Sobol indices
  with their 95 % bootstrap confidence (SALib's ``analyze.sobol``, Saltelli/Jansen estimators);
- ``dgsm.csv`` (with gradients): the derivative-based measures ``nu_i = E[(df/dx_i)^2]`` over
  the runs and, for uniform and normal inputs, the upper bound they give on the total Sobol
  index, ``S_Ti <= C_i nu_i / Var f`` with the Poincare constant ``C_i = (b - a)^2 / pi^2``
  (uniform on [a, b]) or ``sigma^2`` (normal).
"""
from __future__ import annotations

import math
import os

import numpy as np

#: at most this many metrics and inputs in one scatter figure
MAX_PANELS = 8


def write_figures(table, study, definition, folder):
    """Write the files of the module docstring that apply; returns {name: path}."""
    import matplotlib
    matplotlib.use("Agg")
    ok = table[table["status"] == "ok"] if len(table) else table
    names = [w.name for w in study.wanted]
    paths = {}
    if len(ok):
        paths["scatter"] = _scatter(ok, list(study.inputs), names, folder, len(table))
        if definition["sample"]:
            paths["histograms"] = _histograms(ok, names, folder)
    if definition["design"] == "sobol" and len(table):
        paths.update(_sobol(table, definition, names, folder))
    if study.gradients and len(ok):
        paths["dgsm"] = _dgsm(ok, study, definition, folder)
    return paths


def _scatter(ok, inputs, names, folder, n_all):
    import matplotlib.pyplot as plt
    rows, cols = names[:MAX_PANELS], inputs[:MAX_PANELS]
    fig, axes = plt.subplots(len(rows), len(cols), squeeze=False, sharex="col",
                             figsize=(2.6 * len(cols) + 1, 1.9 * len(rows) + 1),
                             layout="constrained")
    for i, m in enumerate(rows):
        for j, x in enumerate(cols):
            ax = axes[i][j]
            ax.plot(ok[x], ok[m], ".", ms=3)
            if j == 0:
                ax.set_ylabel(m, fontsize=7)
            if i == len(rows) - 1:
                ax.set_xlabel(x, fontsize=8)
            ax.tick_params(labelsize=6)
    more = "" if len(names) <= MAX_PANELS else f"; the first {MAX_PANELS} of {len(names)} metrics"
    fig.suptitle(f"{len(ok)} of {n_all} runs succeeded{more}", fontsize=9)
    return _save(fig, folder, "scatter.png")


def _histograms(ok, names, folder):
    import matplotlib.pyplot as plt
    n = len(names)
    ncol = min(4, n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, squeeze=False, figsize=(3 * ncol, 2.2 * nrow),
                             layout="constrained")
    for k, ax in enumerate(axes.ravel()):
        if k >= n:
            ax.axis("off")
            continue
        y = ok[names[k]].to_numpy(dtype=float)
        y = y[np.isfinite(y)]
        if len(y):
            ax.hist(y, bins=min(40, max(5, int(np.sqrt(len(y))))))
        ax.set_title(f"{names[k]} ({len(y)} runs)", fontsize=7)
        ax.tick_params(labelsize=6)
    return _save(fig, folder, "histograms.png")


def sobol_indices(table, definition, names):
    """Rows (metric, input, S1, S1_conf, ST, ST_conf, note) of SALib's Sobol analysis; a
    metric with NaN in any run (a failed run, a crossing that never happens) has none."""
    from SALib.analyze import sobol
    from .design import Distribution, sobol_problem
    dists = [Distribution(n, k, tuple(a)) for n, k, a in definition["sample"]]
    problem = sobol_problem(dists)
    out = []
    for m in names:
        y = table.sort_values("run")[m].to_numpy(dtype=float)
        if not np.all(np.isfinite(y)):
            out += [(m, d.name, *[math.nan] * 4, f"{int(np.sum(~np.isfinite(y)))} runs without "
                                                  f"a value") for d in dists]
            continue
        if np.ptp(y) == 0:
            out += [(m, d.name, 0.0, 0.0, 0.0, 0.0, "constant") for d in dists]
            continue
        r = sobol.analyze(problem, y, calc_second_order=False, seed=definition["seed"])
        out += [(m, d.name, float(r["S1"][j]), float(r["S1_conf"][j]), float(r["ST"][j]),
                 float(r["ST_conf"][j]), "") for j, d in enumerate(dists)]
    return out


def _sobol(table, definition, names, folder):
    import matplotlib.pyplot as plt
    import pandas as pd
    rows = sobol_indices(table, definition, names)
    df = pd.DataFrame(rows, columns=["metric", "input", "S1", "S1_conf", "ST", "ST_conf", "note"])
    csv = os.path.join(folder, "sobol.csv")
    df.to_csv(csv, index=False)
    shown = [m for m in names if np.isfinite(df[df.metric == m]["ST"]).all()][:MAX_PANELS]
    if not shown:
        return {"sobol_csv": csv}
    inputs = [s[0] for s in definition["sample"]]
    fig, axes = plt.subplots(len(shown), 1, squeeze=False, figsize=(6, 1.6 * len(shown) + 0.8),
                             layout="constrained")
    x = np.arange(len(inputs))
    for ax, m in zip(axes[:, 0], shown, strict=True):
        d = df[df.metric == m]
        ax.bar(x - 0.2, d["S1"], 0.4, yerr=d["S1_conf"], label="first order S1")
        ax.bar(x + 0.2, d["ST"], 0.4, yerr=d["ST_conf"], label="total ST")
        ax.set_xticks(x, inputs, fontsize=7)
        ax.set_ylabel(m, fontsize=7)
    axes[0, 0].legend(fontsize=7)
    return {"sobol_csv": csv, "sobol": _save(fig, folder, "sobol.png")}


def dgsm(ok, study, definition):
    """Rows (metric, input, nu, bound on S_T) of the derivative-based measures."""
    consts = {}
    for name, kind, a in definition["sample"]:
        if kind == "uniform":
            consts[name] = (a[1] - a[0]) ** 2 / math.pi ** 2
        elif kind == "normal":
            consts[name] = a[1] ** 2
    out = []
    for w in study.wanted:
        if w.functional is None:
            continue
        var = float(np.var(ok[w.name].to_numpy(dtype=float)))
        for x in study.inputs:
            g = ok[f"d({w.name})/d({x})"].to_numpy(dtype=float)
            nu = float(np.mean(g ** 2))
            bound = consts[x] * nu / var if x in consts and var > 0 else math.nan
            out.append((w.name, x, nu, bound))
    return out


def _dgsm(ok, study, definition, folder):
    import pandas as pd
    df = pd.DataFrame(dgsm(ok, study, definition), columns=["metric", "input", "nu", "ST_bound"])
    path = os.path.join(folder, "dgsm.csv")
    df.to_csv(path, index=False)
    return path


def _save(fig, folder, name):
    import matplotlib.pyplot as plt
    path = os.path.join(folder, name)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
