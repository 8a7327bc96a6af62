"""The paper's claims at the paper's sizes, on an ensemble (slow: run with -m slow).

The claims, the paper's values and uncertainties and the tests are the one
table the reproduction uses (`granular_crack.reproduce.measures.CLAIMS`).
This runs the experiments for ``SEEDS`` seeds (the ensemble
docs/reproduction.md was made with) and checks each verdict against the
one docs/reproduction.md states, written here by hand: a change of the
engine or the estimators that moves a verdict fails here.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from granular_crack.reproduce import CLAIMS, Runs, experiments, measure, verdict

pytestmark = pytest.mark.slow

#: The ensemble of docs/reproduction.md: 480 runs, about an hour on one core of the
#: development machine (3602 s on 2026-12-16, beside other work).
SEEDS = tuple(range(1, 41))

#: The verdicts docs/reproduction.md states (by claim key).
EXPECTED = {
    "fav_25": "differs",
    "fav_100": "agrees",
    "fav_10": "agrees",
    "fav_falls": "agrees",
    "nu_max_1": "differs",
    "nu_max_9": "differs",
    "nu_max_order": "agrees",
    "tau": "agrees",
    "osc_1": "agrees",
    "osc_3": "differs",
    "early": "differs",
    "beta_1": "differs",
    "changes": "differs",
    "clusters": "agrees",
    "depth": "agrees",
}


def test_every_claim_has_its_expected_verdict_here() -> None:
    assert set(EXPECTED) == {c.key for c in CLAIMS}


def test_the_verdicts_of_the_reproduction_hold(tmp_path: Path) -> None:
    """GRANULAR_CRACK_RUNS names a folder of run files to reuse (``granular-crack reproduce --runs``).

    The runs are reused only where scene and version match, as the reproduction reuses them.
    """
    exps = experiments(seeds=SEEDS)
    folder = Path(os.environ.get("GRANULAR_CRACK_RUNS", tmp_path / "runs"))
    runs = Runs(exps, folder, fresh=False, quiet=True)
    numbers = measure(runs, exps, n_boot=100)
    got = {c.key: verdict(c, numbers[c.key]) for c in CLAIMS}
    assert got == EXPECTED
