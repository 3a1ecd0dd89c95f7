"""The search for a consistent mode combination at a start or a switching instant.

Given a combination to start from, a check of a combination (which elements' invariants fail in
it) and each element's order of modes to try, the search returns the first consistent
combination it finds:

0. **One element changed.** The failing elements' other modes, one element at a time, in order:
   the nearest consistent combination, where there is one (one element switching, as at most
   events).
1. **Fixed-point iteration.** Every element whose invariants fail moves, all at once, to the
   first mode in its order in which its own invariants hold with the others where they are (a
   sliding direction from the sign of its slip, stuck where its torque is within capacity), and
   the combined combination is checked; this repeats until one is consistent, or it cycles. It
   resolves elements that switch together independently (a chain of clutches engaging at one
   instant) with a few checks per element, where a search that changes one element at a time
   needs a number that grows exponentially with them.
2. **Breadth-first search** from the start, one element changed at a time, as far as a budget
   of checks allows (the checks made so far are reused): for elements whose modes depend on each
   other's (two clutches in series under load).

A check is the expensive part (a reduced DAE per new combination), so each combination is
checked at most once.
"""
from __future__ import annotations

from collections import deque


def search(start, check, order, budget=300):
    """``(combination, payload, checked)``, or ``(None, None, checked)`` when none is found.

    ``check(C)`` returns ``(bad, payload)``: the indices of the elements whose invariants fail in
    combination ``C`` (empty: consistent) and what to return for it; ``order(C, k)`` the mode
    codes to try for element ``k`` from ``C``, in order; ``budget``: the most combinations
    checked."""
    start = tuple(start)
    seen = {}

    def look(C):
        if C not in seen:
            if len(seen) >= budget:
                return None
            seen[C] = check(C)
        return seen[C]

    # 0. one failing element changed: the nearest consistent combination, in the order of a
    # breadth-first search (its checks are the fixed-point iteration's first ones)
    r = look(start)
    if r is None:
        return None, None, len(seen)
    if not r[0]:
        return start, r[1], len(seen)
    for k in sorted(r[0]):
        for code in order(start, k):
            C = start[:k] + (code,) + start[k + 1:]
            rk = look(C) if code != start[k] else None
            if rk is not None and not rk[0]:
                return C, rk[1], len(seen)
    # 1. fixed-point iteration: every failing element to its first locally consistent mode
    C, visited = start, set()
    while C not in visited:
        visited.add(C)
        r = look(C)
        if r is None:
            break
        bad, payload = r
        if not bad:
            return C, payload, len(seen)
        new = list(C)
        for k in sorted(bad):
            for code in order(C, k):
                if code == C[k]:
                    continue
                rk = look(C[:k] + (code,) + C[k + 1:])
                if rk is not None and k not in rk[0]:
                    new[k] = code
                    break
        C = tuple(new)
    # 2. breadth-first, one element at a time
    frontier, queued = deque([start]), {start}
    while frontier:
        C = frontier.popleft()
        r = look(C)
        if r is None:
            break
        bad, payload = r
        if not bad:
            return C, payload, len(seen)
        for k in sorted(bad):
            for code in order(C, k):
                C2 = C[:k] + (code,) + C[k + 1:]
                if code != C[k] and C2 not in queued:
                    queued.add(C2)
                    frontier.append(C2)
    return None, None, len(seen)
