"""Graph algorithms on equation/unknown incidence: maximum matching and block-triangular order."""
from __future__ import annotations

from collections import deque


def maximum_matching(n_eq, n_var, incidence):
    """Maximum bipartite matching by breadth-first augmenting paths (after a greedy start).

    ``incidence[i]`` lists the unknowns of equation ``i``. Returns ``(eq_to_var, var_to_eq)`` with
    -1 for unmatched entries.
    """
    eq_to_var = [-1] * n_eq
    var_to_eq = [-1] * n_var
    for i in range(n_eq):
        for j in incidence[i]:
            if var_to_eq[j] == -1:
                eq_to_var[i] = j
                var_to_eq[j] = i
                break
    for i in range(n_eq):
        if eq_to_var[i] != -1:
            continue
        reached_from = {}  # unknown -> equation it was reached from
        queue = deque([i])
        free = -1
        while queue and free < 0:
            e = queue.popleft()
            for j in incidence[e]:
                if j in reached_from:
                    continue
                reached_from[j] = e
                if var_to_eq[j] == -1:
                    free = j
                    break
                queue.append(var_to_eq[j])
        j = free
        while j >= 0:  # flip the path back to equation i
            e = reached_from[j]
            nxt = eq_to_var[e]
            eq_to_var[e] = j
            var_to_eq[j] = e
            j = nxt
    return eq_to_var, var_to_eq


def strongly_connected_blocks(n, successors):
    """Tarjan's algorithm (iterative). Returns SCCs in reverse topological order of the graph
    ``i -> successors[i]``; for a dependency graph (``i`` needs ``j``) that is solve order."""
    index = [0]
    idx = [-1] * n
    low = [0] * n
    on_stack = [False] * n
    stack = []
    blocks = []
    for start in range(n):
        if idx[start] != -1:
            continue
        work = [(start, iter(successors[start]))]
        idx[start] = low[start] = index[0]
        index[0] += 1
        stack.append(start)
        on_stack[start] = True
        while work:
            v, it = work[-1]
            pushed = False
            for w in it:
                if idx[w] == -1:
                    idx[w] = low[w] = index[0]
                    index[0] += 1
                    stack.append(w)
                    on_stack[w] = True
                    work.append((w, iter(successors[w])))
                    pushed = True
                    break
                if on_stack[w]:
                    low[v] = min(low[v], idx[w])
            if pushed:
                continue
            work.pop()
            if work:
                u = work[-1][0]
                low[u] = min(low[u], low[v])
            if low[v] == idx[v]:
                block = []
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    block.append(w)
                    if w == v:
                        break
                blocks.append(block)
    return blocks
