"""Per-call CPU times of solvers in both orders: back to back and interleaved in blocks.

Which solver ran just before a call changes the call's time: a solver called right after
another library's finds its code and data out of the caches, and one called after itself
finds them in. So a comparison is run in every order, and the headline is the order least
favourable to the first solver:

- *back to back*: all targets of one solver, then all of the next, in the order given and
  in the reverse order;
- *interleaved*: blocks of ``k`` targets per solver, the solvers taking turns block by
  block (``k = 1``: target by target).

Every call is timed alone by a CPU clock (``time.thread_time_ns`` by default: this thread,
so that BLAS threads spinning after a call do not count), the clock's own cost, measured the
same way around a no-op, taken off each median. Use::

    from orders import compare
    cmp = compare({"endoik": ours, "RTB": theirs}, {"endoik": Y, "RTB": poses})
    print(cmp.text("3R arm"))
    cmp.worst_ratio("RTB")       # endoik's median over RTB's, the less favourable order

``solvers`` maps a name to a callable of one argument, ``targets`` the same names to the
sequences of arguments (one per target, the same targets in each solver's form). The first
solver is the one the ratios are of. Each solver is called once on its first target before
timing (compiles, caches of its own).
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Orders", "Timing", "compare"]


@dataclass(frozen=True)
class Timing:
    """One solver's per-call CPU times in one order (microseconds, the clock's cost taken off).

    Parameters
    ----------
    median, q1, q3 : float
        The median and the quartiles of the per-call times.
    calls : int
        The calls timed.
    """

    median: float
    q1: float
    q3: float
    calls: int

    @property
    def iqr(self) -> float:
        """The interquartile range."""
        return self.q3 - self.q1


@dataclass
class Orders:
    """The timings of :func:`compare`: ``timings[order][solver]`` for each order's label.

    Parameters
    ----------
    names : tuple of str
        The solvers, the first one's ratios reported.
    timings : dict
        ``{order label: {solver: Timing}}``.
    clock_us : float
        The clock's own cost per call, taken off every time.
    load : tuple of float
        The 1-minute load average (``os.getloadavg``) before and after.
    outputs : dict
        Each solver's return values, one per target, from an untimed pass after the timed
        ones (the timed calls keep nothing, so that no order holds more objects than another).
    """

    names: tuple[str, ...]
    timings: dict[str, dict[str, Timing]]
    clock_us: float
    load: tuple[float, float]
    outputs: dict[str, list[Any]] = field(default_factory=dict, repr=False)

    def ratio(self, order: str, peer: str) -> float:
        """The first solver's median over ``peer``'s in ``order``."""
        t = self.timings[order]
        return t[self.names[0]].median / t[peer].median

    def worst(self, peer: str) -> str:
        """The order least favourable to the first solver against ``peer``."""
        return max(self.timings, key=lambda order: self.ratio(order, peer))

    def worst_ratio(self, peer: str) -> float:
        """:meth:`ratio` in the order :meth:`worst`: the headline."""
        return self.ratio(self.worst(peer), peer)

    def best_ratio(self, peer: str) -> float:
        """:meth:`ratio` in the order most favourable to the first solver."""
        return min(self.ratio(order, peer) for order in self.timings)

    def text(self, title: str) -> str:
        """A Markdown table: each order's medians, quartiles and ratios, then the headline."""
        first, peers = self.names[0], self.names[1:]
        head = ["order", *(f"{n} CPU us (q1-q3)" for n in self.names),
                *(f"{first} / {p}" for p in peers)]
        lines = [f"{title} [load {self.load[0]:.2f} -> {self.load[1]:.2f} on "
                 f"{os.cpu_count()} CPUs; clock's own cost {self.clock_us:.2f} us taken off]",
                 "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for order, t in self.timings.items():
            cells = [order, *(f"{t[n].median:.2f} ({t[n].q1:.2f}-{t[n].q3:.2f})"
                              for n in self.names),
                     *(f"{self.ratio(order, p):.3f}" for p in peers)]
            lines.append("| " + " | ".join(cells) + " |")
        for p in peers:
            lines.append(f"{first} / {p}: {self.worst_ratio(p):.3f} in the less favourable "
                         f"order ({self.worst(p)}), {self.best_ratio(p):.3f} in the most")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready timings, ratios and load."""
        return {"names": list(self.names), "clock_us": self.clock_us, "load": list(self.load),
                "timings": {o: {n: vars(t) for n, t in ts.items()}
                            for o, ts in self.timings.items()},
                "ratios": {o: {p: self.ratio(o, p) for p in self.names[1:]}
                           for o in self.timings},
                "worst": {p: {"order": self.worst(p), "ratio": self.worst_ratio(p)}
                          for p in self.names[1:]}}


def _timing(ns: list[int], clock_ns: float) -> Timing:
    q1, med, q3 = statistics.quantiles(ns, n=4) if len(ns) > 1 else (ns[0],) * 3
    return Timing((med - clock_ns) / 1e3, (q1 - clock_ns) / 1e3, (q3 - clock_ns) / 1e3,
                  len(ns))


def _calls(fn: Callable[[Any], Any], args: Sequence[Any], clock: Callable[[], int],
           ns: list[int]) -> None:
    """``fn(a)`` for each ``a`` of ``args``, each call's CPU nanoseconds appended to ``ns``."""
    for a in args:
        t0 = clock()
        fn(a)
        ns.append(clock() - t0)


def compare(solvers: Mapping[str, Callable[[Any], Any]], targets: Mapping[str, Sequence[Any]],
            *, blocks: Sequence[int] = (1, 10),
            clock: Callable[[], int] = time.thread_time_ns) -> Orders:
    """Time every solver per call, back to back in both orders and interleaved in blocks.

    Parameters
    ----------
    solvers : mapping of str to callable
        Name to a function of one target; the first is the one whose ratios are reported.
    targets : mapping of str to sequence
        Name to that solver's arguments, the same targets for each, of the same length.
    blocks : sequence of int
        The block sizes of the interleaved orders (1: target by target).
    clock : callable
        A CPU clock in nanoseconds (``time.process_time_ns`` for solvers running threads).

    Returns
    -------
    Orders
        The timings; :meth:`Orders.worst_ratio` is the headline.
    """
    names = tuple(solvers)
    P = len(targets[names[0]])
    if len(names) < 2 or any(len(targets[n]) != P for n in names) or P < 1:
        raise ValueError("compare: two solvers or more, each with the same number of targets")
    load0 = os.getloadavg()[0]
    for n in names:
        solvers[n](targets[n][0])
    noop: list[int] = []
    _calls(lambda _a: None, range(max(P, 1000)), clock, noop)
    clock_ns = statistics.median(noop)
    timings: dict[str, dict[str, Timing]] = {}
    for order in (names, names[::-1]):
        ns: dict[str, list[int]] = {n: [] for n in names}
        for n in order:
            _calls(solvers[n], targets[n], clock, ns[n])
        timings["back to back: " + ", ".join(order)] = {n: _timing(ns[n], clock_ns)
                                                       for n in names}
    for k in blocks:
        ns = {n: [] for n in names}
        for lo in range(0, P, k):
            for n in names:
                _calls(solvers[n], targets[n][lo:lo + k], clock, ns[n])
        label = "interleaved, target by target" if k == 1 else f"interleaved, blocks of {k}"
        timings[label] = {n: _timing(ns[n], clock_ns) for n in names}
    outputs = {n: [solvers[n](a) for a in targets[n]] for n in names}
    return Orders(names, timings, clock_ns / 1e3, (load0, os.getloadavg()[0]), outputs)
