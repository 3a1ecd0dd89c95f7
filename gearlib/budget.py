"""The budget of mode switches: chatter and Zeno behaviour are stopped, by rate, not by count.

- **Zeno, by accumulation**: an element whose stick-slip cycles (a switch to the next-but-one
  switch of the same element, compared with the cycle two switches earlier) shrink by at least
  ``zeno_ratio`` ``zeno_cycles`` times in a row; reported with the extrapolated accumulation time.
- **Zeno, at an instant**: more than ``zeno_count`` switches within ``zeno_window`` seconds.
- **Chatter, by rate**: more than ``max_event_rate * event_window`` switches within
  ``event_window`` seconds of simulated time (a steady limit cycle runs as long as asked).
- **A fixed budget**: more than ``max_events`` switches in the run, where one is set.
"""
from __future__ import annotations

from collections import Counter, deque

import numpy as np

#: switch times kept per element, for the message about the element that chatters
_KEEP = 50


class SwitchBudget:
    """Switches counted against the limits of ``sim`` (a :class:`gearlib.simulate.Simulator`);
    ``names``: the switching elements' names, by index."""

    def __init__(self, sim, names):
        self.sim = sim
        self.names = list(names)
        self.n_events = 0
        self.switch_count = Counter()
        self.recent = deque()  # switch times within the last zeno_window
        self.window = deque()  # switch times within the last event_window
        self.cycles = {}  # element -> its last switch times, for the cycle ratios
        self.last = {}  # element -> its last _KEEP switch times

    def count(self, t, k):
        """Count a switch of element ``k`` at ``t``: None, or ``(message, reason)`` where a
        limit is exceeded."""
        sim = self.sim
        self.n_events += 1
        self.switch_count[k] += 1
        self.last.setdefault(k, deque(maxlen=_KEEP)).append(t)
        self.recent.append(t)
        while self.recent and t - self.recent[0] > sim.zeno_window:
            self.recent.popleft()
        stop = self._shrinking_cycles(t, k)
        if stop is None and len(self.recent) > sim.zeno_count:
            name = self.names[k]
            stop = (f"Zeno behaviour: {len(self.recent)} mode switches within {sim.zeno_window:g} s "
                    f"before t = {t:.9g} s, the last of {name}; the switches accumulate. Check the "
                    f"friction and normal-force parameters of {name}.", "Zeno")
        if stop is not None:
            return stop
        self.window.append(t)
        while t - self.window[0] > sim.event_window:
            self.window.popleft()
        if len(self.window) > sim.max_event_rate * sim.event_window:
            return self._chatter(t, f"{len(self.window)} mode switches within {sim.event_window:g} "
                                    f"s of simulated time (more than max_event_rate = "
                                    f"{sim.max_event_rate:g} per s)", "max_event_rate")
        if sim.max_events is not None and self.n_events > sim.max_events:
            return self._chatter(t, f"event budget of {sim.max_events} mode switches exhausted",
                                 "max_events")
        return None

    def _shrinking_cycles(self, t, k):
        nc = self.sim.zeno_cycles
        if nc <= 0:
            return None
        ts = self.cycles.setdefault(k, deque(maxlen=nc + 4))
        ts.append(t)
        if len(ts) < nc + 4:
            return None
        v = np.array(ts)
        cyc = v[2:] - v[:-2]  # switch to next-but-one switch: one stick-slip cycle
        if not np.all(cyc > 0):
            return None
        # cycles of the same phase (they alternate: from a lock, from a breakaway)
        r = cyc[2:] / cyc[:-2]
        if not np.all(r <= self.sim.zeno_ratio):
            return None
        q = float(np.exp(np.mean(np.log(r))))
        t_acc = t + cyc[-1] * q / (1.0 - q)
        name = self.names[k]
        return (f"Zeno behaviour: the stick-slip cycles of {name} shrink {nc} times in a row (by a "
                f"factor {q:.3g} per cycle, the last {cyc[-1]:.3g} s) before t = {t:.9g} s; the "
                f"switches accumulate towards t = {t_acc:.9g} s. Check the friction and "
                f"normal-force parameters of {name} and what drives it there.", "Zeno")

    def _chatter(self, t, what, option):
        """The switches of the element that switches most are chatter."""
        top, n = self.switch_count.most_common(1)[0]
        name = self.names[top]
        times = list(self.last[top])
        return (f"{what} at t = {t:.9g} s: {name} chatters ({n} switches, the last {len(times)} "
                f"between {times[0]:.6g} and {times[-1]:.6g} s). Raise {option} or check the "
                f"friction and normal-force parameters of {name}.", "event budget exhausted")
