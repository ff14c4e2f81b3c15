"""Stepping order for Gauss-Seidel: strongly connected components of the connection graph in topological order."""
from __future__ import annotations

from collections.abc import Iterable, Sequence


def strongly_connected_components(nodes: Sequence[str], edges: Iterable[tuple[str, str]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative); components come out in reverse topological order."""
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b in edges:
        if b not in succ[a]:
            succ[a].append(b)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    result: list[list[str]] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            node, i = work.pop()
            if i == 0:
                index[node] = low[node] = counter
                counter += 1
                stack.append(node)
                on_stack.add(node)
            recurse = False
            for j in range(i, len(succ[node])):
                nxt = succ[node][j]
                if nxt not in index:
                    work.append((node, j + 1))
                    work.append((nxt, 0))
                    recurse = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if recurse:
                continue
            if low[node] == index[node]:
                scc = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    scc.append(w)
                    if w == node:
                        break
                result.append(scc)
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
    return result


def stepping_order(nodes: Sequence[str], edges: Iterable[tuple[str, str]],
                   pinned: Sequence[str] = ()) -> tuple[list[str], list[list[str]]]:
    """Gauss-Seidel order: upstream before downstream; inside a cycle the pinned order, then declaration order.

    Returns the flat order and the cycles (strongly connected components with more than one member
    or a self-loop). Ties between independent components keep declaration order.
    """
    edges = list(edges)
    rank = {n: i for i, n in enumerate(nodes)}
    pin = {n: i for i, n in enumerate(pinned)}
    sccs = strongly_connected_components(nodes, edges)
    comp_of = {n: k for k, scc in enumerate(sccs) for n in scc}
    preds: dict[int, set[int]] = {k: set() for k in range(len(sccs))}
    for a, b in edges:
        if comp_of[a] != comp_of[b]:
            preds[comp_of[b]].add(comp_of[a])
    key = {k: min(rank[n] for n in scc) for k, scc in enumerate(sccs)}
    done: set[int] = set()
    order: list[str] = []
    cycles: list[list[str]] = []
    self_loops = {a for a, b in edges if a == b}
    while len(done) < len(sccs):
        ready = [k for k in preds if k not in done and preds[k] <= done]
        k = min(ready, key=lambda c: key[c])
        members = sorted(sccs[k], key=lambda n: (pin.get(n, len(pin)), rank[n]))
        if len(members) > 1 or members[0] in self_loops:
            cycles.append(members)
        order.extend(members)
        done.add(k)
    return order, cycles
