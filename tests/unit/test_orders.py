"""The benchmarks' order harness (``benchmarks/orders.py``) on solvers of known cost: a fake
CPU clock that each call advances by its cost, the first solver slower when it follows the
other (its caches cold), so that every order's medians and ratios are known exactly."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import orders


class _Machine:
    """A clock in nanoseconds; ``ours`` costs 100 after itself and 400 after ``peer``, which
    always costs 200; reading the clock costs 10."""

    def __init__(self) -> None:
        self.now = 0
        self.last = ""

    def clock(self) -> int:
        self.now += 10
        return self.now

    def ours(self, y: int) -> int:
        self.now += 100 if self.last == "ours" else 400
        self.last = "ours"
        return 2 * y

    def peer(self, y: int) -> int:
        self.now += 200
        self.last = "peer"
        return 3 * y


@pytest.mark.unit
def test_each_order_is_timed_and_the_headline_is_the_less_favourable() -> None:
    m = _Machine()
    targets = list(range(40))
    got = orders.compare({"ours": m.ours, "peer": m.peer}, {"ours": targets, "peer": targets},
                         blocks=(1, 10), clock=m.clock)
    assert list(got.timings) == ["back to back: ours, peer", "back to back: peer, ours",
                                 "interleaved, target by target", "interleaved, blocks of 10"]
    assert got.clock_us == pytest.approx(0.01)  # a no-op's reading, taken off every call
    back = got.timings["back to back: ours, peer"]
    assert back["ours"].median == pytest.approx(0.1) and back["peer"].median == pytest.approx(0.2)
    assert got.ratio("back to back: peer, ours", "peer") == pytest.approx(0.5)
    assert got.ratio("interleaved, target by target", "peer") == pytest.approx(2.0)
    # blocks of 10: one cold call in ten, the median a warm one
    assert got.ratio("interleaved, blocks of 10", "peer") == pytest.approx(0.5)
    assert got.worst("peer") == "interleaved, target by target"
    assert got.worst_ratio("peer") == pytest.approx(2.0)
    assert got.best_ratio("peer") == pytest.approx(0.5)
    assert got.outputs == {"ours": [2 * y for y in targets], "peer": [3 * y for y in targets]}
    assert all(t.calls == 40 for ts in got.timings.values() for t in ts.values())
    text = got.text("fake")
    assert "2.000 in the less favourable order (interleaved, target by target)" in text
    assert got.as_dict()["worst"]["peer"]["ratio"] == pytest.approx(2.0)


@pytest.mark.unit
def test_solvers_without_the_same_targets_are_refused() -> None:
    with pytest.raises(ValueError, match="same number of targets"):
        orders.compare({"a": abs, "b": abs}, {"a": [1, 2], "b": [1]})
    with pytest.raises(ValueError, match="two solvers"):
        orders.compare({"a": abs}, {"a": [1]})
