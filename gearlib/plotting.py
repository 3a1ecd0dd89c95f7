"""Figures of results that stay readable: a signal that oscillates faster than the pixels is
drawn as its min/max envelope per pixel column, and mode switches are marked by lines with a
legend (component and the mode it switches to)."""
from __future__ import annotations

import numpy as np

#: more samples than this on a panel's time span: drawn as the envelope of as many bins
ENVELOPE_BINS = 1500


def envelope(t, y, bins=ENVELOPE_BINS):
    """(bin times, min, max, mean) of ``y`` over ``bins`` equal time bins, or None where the
    signal has at most ``2 * bins`` samples (then it is drawn as it is)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(t) <= 2 * bins or t[-1] <= t[0]:
        return None
    edges = np.linspace(t[0], t[-1], bins + 1)
    k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, bins - 1)
    lo = np.full(bins, np.inf)
    hi = np.full(bins, -np.inf)
    np.minimum.at(lo, k, y)
    np.maximum.at(hi, k, y)
    s = np.bincount(k, weights=y, minlength=bins)
    n = np.bincount(k, minlength=bins)
    keep = n > 0
    mid = 0.5 * (edges[:-1] + edges[1:])
    return mid[keep], lo[keep], hi[keep], s[keep] / n[keep]


def draw(ax, t, y, **line):
    """Plot ``y(t)`` on ``ax``: as it is, or as its envelope where it is denser than the bins."""
    env = envelope(t, y)
    if env is None:
        return ax.plot(t, y, **line)[0]
    tm, lo, hi, mean = env
    (h,) = ax.plot(tm, mean, **line)
    ax.fill_between(tm, lo, hi, color=h.get_color(), alpha=0.35, lw=0, label="_envelope")
    return h


def mark_events(axes, events, labels):
    """A vertical line at each mode switch on every axis of ``axes``; one legend entry (on the
    first axis) per component and mode switched to. ``labels(component, code)`` names a mode."""
    import matplotlib.pyplot as plt
    kinds = sorted({(e.component, e.to_mode) for e in events})
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    comps = sorted({c for c, _ in kinds})
    styles = ["--", ":", "-.", (0, (1, 3))]
    style = {}
    for c, m in kinds:
        style[(c, m)] = (colors[(comps.index(c) + 1) % len(colors)],
                         styles[len([k for k in style if k[0] == c]) % len(styles)])
    for ax in axes:
        for e in events:
            col, ls = style[(e.component, e.to_mode)]
            ax.axvline(e.time, color=col, ls=ls, lw=0.6, alpha=0.6, zorder=0)
    if kinds:
        from matplotlib.lines import Line2D
        handles = [Line2D([], [], color=style[k][0], ls=style[k][1], lw=0.8) for k in kinds]
        axes[0].legend(handles, [f"{c} -> {labels(c, m)}" for c, m in kinds], fontsize=6,
                       loc="best", ncol=min(3, len(kinds)), title="mode switches",
                       title_fontsize=6)


def plot_results(res, names, ax=None, title=None, events=True):
    """One panel per signal of ``names`` (each labelled with its unit), mode switches marked;
    returns the figure."""
    import matplotlib.pyplot as plt
    if ax is None:
        fig, axes = plt.subplots(len(names), 1, sharex=True, squeeze=False, layout="constrained",
                                 figsize=(8, 1.9 * len(names) + 0.8))
        axes = list(axes[:, 0])
    else:
        fig, axes = ax.figure, [ax] * len(names)
    for a, n in zip(axes, names, strict=True):
        draw(a, res.time, res[n], lw=1.0, label=n)
        u = res.unit(n)
        a.set_ylabel(f"{n} [{u}]" if u else n, fontsize=8)
        a.grid(True, alpha=0.3)
    if events and res.events:
        mark_events(list(dict.fromkeys(axes)), res.events, res.mode_label)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
