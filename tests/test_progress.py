"""Progress reports count avalanches as they happen, with or without a crack map."""

from __future__ import annotations

import functools
import time

import attrs
import numpy as np
import pytest

import granular_crack.engine as engine
from granular_crack.engine.progress import Progress, watch
from granular_crack.scene import Scene


def test_watch_counts_the_filled_rows_of_sizes() -> None:
    sizes = np.zeros(10, dtype=np.int64)
    cracked = np.zeros(20, dtype=np.bool_)
    seen: list[Progress] = []
    with watch(sizes, cracked, seen.append, interval=0.001) as finish:
        sizes[:3] = [1, 4, 2]
        cracked[:7] = True
        deadline = time.monotonic() + 30
        while not any(p.avalanches == 3 for p in seen) and time.monotonic() < deadline:
            time.sleep(0.005)
        finish(3, 7 / 20)
    mid = [p for p in seen if not p.done]
    assert any(p.avalanches == 3 and p.cracked_fraction == 7 / 20 for p in mid)
    assert seen[-1].done and seen[-1].avalanches == 3


@pytest.mark.parametrize("crack_map", [True, False])
def test_a_run_reports_avalanches_while_it_runs(monkeypatch: pytest.MonkeyPatch, crack_map: bool) -> None:
    # Poll far more often than the default, so that a short run is seen mid-way.
    monkeypatch.setattr(engine, "watch", functools.partial(watch, interval=0.0005))
    scene = Scene(width=30, height=30, alpha=0.9, beta=0.25, seed=1, max_avalanches=300, backend="reference")
    scene = attrs.evolve(scene, crack_map=crack_map)
    seen: list[Progress] = []
    result = engine.simulate(scene, progress=seen.append)
    mid = [p.avalanches for p in seen if not p.done]
    assert max(mid) > 0  # with crack_map=False this was 0 until the end
    assert mid == sorted(mid) and max(mid) <= result.n_avalanches
    assert seen[-1].done and seen[-1].avalanches == result.n_avalanches
