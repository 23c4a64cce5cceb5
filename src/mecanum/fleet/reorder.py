"""Zone visit orders that change at run time, kept acyclic incrementally (the ``reorder`` policy).

A :class:`ZoneOrders` holds, for every exclusive zone, the order of its visits — each an
``(enter, exit)`` pair of graph events, ``exit`` None for a robot that ends its route inside the
zone — and the dependency graph they make with the robots' own sequences and the hand-offs. The
zone edges are the consecutive pairs of each order: ``exit`` of a visit → ``enter`` of the next.

:meth:`ZoneOrders.swap` exchanges a visit with the one before it (the switchable pairs of Berndt et
al.'s SADG, decided one pair at a time): three zone edges go, three come, and the swap is made only
if the graph stays acyclic. The check is incremental — Pearce & Kelly's dynamic topological order
(ACM JEA 2006): an edge u → v that agrees with the order costs nothing; one that does not is
searched only between the positions of v and u, which a topological order sorted by the events'
zero-delay release times keeps small (two visits swap when they are close in time). A refused swap
leaves everything as it was.

Pure bookkeeping: no times, no robots' motion (the coordinator decides *whether* a swap pays).
"""

from __future__ import annotations

import numpy as np

from mecanum.fleet.graph import EDGE_KINDS, DependencyGraph, propagate

__all__ = ["ZoneOrders"]

_ZONE = EDGE_KINDS.index("zone")


class ZoneOrders:
    """The zones' visit orders of a fleet run and the acyclic graph they make (see the module notes).

    Parameters
    ----------
    graph : DependencyGraph
        The fleet's graph (:func:`~mecanum.fleet.build_graph`): its zone edges give the initial orders.
    """

    def __init__(self, graph: DependencyGraph) -> None:
        n = graph.size
        self.graph = graph
        self.succ: list[set[int]] = [set() for _ in range(n)]
        self.pred: list[set[int]] = [set() for _ in range(n)]
        self.fixed: set[tuple[int, int]] = set()  # own and hand-off edges: never removed
        for u, v, k in zip(graph.src.tolist(), graph.dst.tolist(), graph.edge_kind.tolist()):
            self.succ[u].add(v)
            self.pred[v].add(u)
            if k != _ZONE:
                self.fixed.add((u, v))
        #: Per zone index, its visits ``[enter, exit]`` in the current order.
        self.seq: dict[int, list[tuple[int, int | None]]] = {}
        #: Per visit's entry event, ``(zone, index in its order)``.
        self.where: dict[int, tuple[int, int]] = {}
        for v, ev in enumerate(graph.events):  # build_graph adds each visit's enter, then its exit
            if ev.kind == "enter":
                seq = self.seq.setdefault(ev.zone, [])
                self.where[v] = (ev.zone, len(seq))
                seq.append((v, None))
            elif ev.kind == "exit":
                seq = self.seq[ev.zone]
                seq[-1] = (seq[-1][0], v)
        # a topological order sorted by zero-delay release time (ties: the graph's own order), so
        # that the events a swap touches are close in it
        kahn = np.empty(n, dtype=np.intp)
        kahn[graph.order] = np.arange(n)
        t = propagate(graph).times if n else np.zeros(0)
        order = np.lexsort((kahn, t))
        pos = np.empty(n, dtype=np.intp)
        pos[order] = np.arange(n)
        self.pos: list[int] = pos.tolist()
        self.swaps = 0
        self.searched = 0  # events visited by the incremental checks (their unit of work)

    # --- reading ---------------------------------------------------------------------------------

    def visits(self, zone: int) -> list[tuple[int, int | None]]:
        """The visits ``(enter, exit)`` of ``zone`` in the current order."""
        return self.seq[zone]

    def exit_of(self, enter: int) -> int | None:
        """The exit event of the visit entered at ``enter`` (None: its robot ends its route in the zone)."""
        z, j = self.where[enter]
        return self.seq[z][j][1]

    def previous(self, enter: int) -> tuple[int, int | None] | None:
        """The visit before the one entered at ``enter`` in its zone's order; None for the first."""
        z, j = self.where[enter]
        return self.seq[z][j - 1] if j > 0 else None

    def following(self, enter: int) -> tuple[int, int | None] | None:
        """The visit after the one entered at ``enter``; None for the last."""
        z, j = self.where[enter]
        seq = self.seq[z]
        return seq[j + 1] if j + 1 < len(seq) else None

    def edges(self) -> list[tuple[int, int]]:
        """Every edge of the current graph, ``(u, v)``."""
        return [(u, v) for u, s in enumerate(self.succ) for v in s]

    def zone_edges(self) -> list[tuple[int, int]]:
        """The current zone edges: exit of a visit → entry of the next, per zone."""
        out = []
        for seq in self.seq.values():
            out.extend((a[1], b[0]) for a, b in zip(seq[:-1], seq[1:]) if a[1] is not None)
        return out

    # --- changing --------------------------------------------------------------------------------

    def swap(self, enter: int) -> tuple[list[tuple[int, int]], list[tuple[int, int]]] | None:
        """Move the visit entered at ``enter`` ahead of the one before it in its zone, if the graph
        stays acyclic. Returns the zone edges removed and added, or None (nothing changed) when the
        visit is its zone's first, the one before it ends its route in the zone or is of the same
        robot, it itself has no exit (its robot would park in the zone before the other's visit), or
        the swap would close a cycle."""
        z, j = self.where[enter]
        seq = self.seq[z]
        if j == 0:
            return None
        a_enter, a_exit = seq[j - 1]
        b_exit = seq[j][1]
        robot = self.graph.robot
        if a_exit is None or b_exit is None or robot[a_enter] == robot[enter]:
            return None
        p_exit = seq[j - 2][1] if j >= 2 else None
        n_enter = seq[j + 1][0] if j + 1 < len(seq) else None
        removed = [(a_exit, enter)] + ([(p_exit, a_enter)] if p_exit is not None else []) + \
                  ([(b_exit, n_enter)] if n_enter is not None else [])
        added = [(b_exit, a_enter)] + ([(p_exit, enter)] if p_exit is not None else []) + \
                ([(a_exit, n_enter)] if n_enter is not None else [])
        for u, v in removed:
            self._unlink(u, v)
        undo: dict[int, int] = {}
        done: list[tuple[int, int]] = []
        for u, v in added:
            if not self._link(u, v, undo):
                for x, y in done:
                    self._unlink(x, y)
                for u2, v2 in removed:
                    self._relink(u2, v2)
                for w, p in undo.items():
                    self.pos[w] = p
                return None
            done.append((u, v))
        seq[j - 1], seq[j] = seq[j], seq[j - 1]
        self.where[enter] = (z, j - 1)
        self.where[a_enter] = (z, j)
        self.swaps += 1
        return removed, added

    def _unlink(self, u: int, v: int) -> None:
        if (u, v) not in self.fixed:  # a zone edge that is also a robot's own edge stays
            self.succ[u].discard(v)
            self.pred[v].discard(u)

    def _relink(self, u: int, v: int) -> None:
        self.succ[u].add(v)
        self.pred[v].add(u)

    def _link(self, u: int, v: int, undo: dict[int, int]) -> bool:
        """Add u → v keeping ``pos`` a topological order (Pearce–Kelly); False (nothing added,
        ``pos`` possibly changed, its old values in ``undo``) if it would close a cycle."""
        pos = self.pos
        lo, hi = pos[v], pos[u]
        if lo > hi:
            self._relink(u, v)
            return True
        if u == v:
            return False
        fwd, stack, seen = [], [v], {v}
        while stack:  # forward from v, among the events placed before u
            w = stack.pop()
            fwd.append(w)
            for x in self.succ[w]:
                px = pos[x]
                if px == hi:
                    return False  # reaches u: a cycle
                if px < hi and x not in seen:
                    seen.add(x)
                    stack.append(x)
        back, stack, seen_b = [], [u], {u}
        while stack:  # backward from u, among the events placed after v
            w = stack.pop()
            back.append(w)
            for x in self.pred[w]:
                if pos[x] > lo and x not in seen_b:
                    seen_b.add(x)
                    stack.append(x)
        self.searched += len(fwd) + len(back)
        back.sort(key=pos.__getitem__)
        fwd.sort(key=pos.__getitem__)
        moved = back + fwd
        slots = sorted(pos[w] for w in moved)
        for w, p in zip(moved, slots):
            undo.setdefault(w, pos[w])
            pos[w] = p
        self._relink(u, v)
        return True
