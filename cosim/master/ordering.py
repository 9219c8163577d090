"""The Gauss-Seidel order of a system, and what an order means for its feedback cycles."""
from __future__ import annotations

import heapq
from collections import defaultdict
from typing import Mapping, Sequence

from puma_cosim.master.system import System
from puma_cosim.errors import one_line


def default_order(system: System) -> list[str]:
    """Gauss-Seidel order: Kahn topological order of the output-feeds-input graph.

    Among ready components the one earliest in the system's component order goes first;
    when only cycles remain, the remaining component earliest in that order is taken
    (its incoming connections then see values of t_n).
    """
    names = list(system.components)
    rank = {n: i for i, n in enumerate(names)}
    succ: dict[str, set[str]] = defaultdict(set)
    indeg = dict.fromkeys(names, 0)
    for c in system.connections:
        a, b = c.start_element, c.end_element
        if a != b and a in indeg and b in indeg and b not in succ[a]:  # unknown: validation's
            succ[a].add(b)
            indeg[b] += 1
    ready = [rank[n] for n in names if indeg[n] == 0]
    heapq.heapify(ready)
    done: list[str] = []
    remaining = set(names)
    while remaining:
        if not ready:  # only cycles left: break at the earliest remaining component
            heapq.heappush(ready, min(rank[n] for n in remaining))
        name = names[heapq.heappop(ready)]
        if name not in remaining:
            continue
        remaining.discard(name)
        done.append(name)
        for b in succ[name]:
            indeg[b] -= 1
            if indeg[b] == 0 and b in remaining:
                heapq.heappush(ready, rank[b])
    return done


def order_notes(system: System, order: Sequence[str]) -> list[str]:
    """What a Gauss-Seidel ``order`` means for feedback loops, one line per cycle.

    For every cycle of the output-feeds-input graph (self-loops aside), the note
    names its instances and the connections that run against ``order``: their
    inputs hold the source's value of t_n, not t_{n+1}. Empty for an acyclic system
    stepped in a topological order.
    """
    position = {name: i for i, name in enumerate(order)}
    succ: dict[str, set[str]] = defaultdict(set)
    for c in system.connections:
        if c.start_element != c.end_element and c.start_element in position \
                and c.end_element in position:
            succ[c.start_element].add(c.end_element)
    notes = []
    for cycle in _cycles(list(system.components), succ):
        members = set(cycle)
        back = [str(c) for c in system.connections
                if c.start_element in members and c.end_element in members
                and c.start_element != c.end_element
                and position[c.start_element] > position[c.end_element]]
        first = min(cycle, key=position.__getitem__)
        notes.append(f"gauss-seidel: {', '.join(sorted(cycle, key=position.__getitem__))} "
                     f"form a feedback cycle; the order {', '.join(order)} breaks it at "
                     f"'{first}': {'; '.join(back)} hold{'s' if len(back) == 1 else ''} "
                     "the source's value of t_n")
    return [one_line(note) for note in notes]


def _cycles(names: list[str], succ: Mapping[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (iterative Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in names:
        if root in index:
            continue
        work = [(root, iter(sorted(succ.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(succ.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(component)
    return found
