"""The tqdm.auto progress bar of a run (a widget in notebooks, text elsewhere)."""

from __future__ import annotations

import io

import pytest

import granular_crack as gc

SCENE = gc.Scene(width=16, height=16, alpha=0.9, beta=0.25, seed=1, max_avalanches=25)


def test_progress_bar_counts_the_avalanches() -> None:
    out = io.StringIO()
    result = gc.simulate(SCENE, progress=gc.ProgressBar(file=out))
    text = out.getvalue()
    assert f"{result.n_avalanches}/25" in text
    assert f"nu={result.cracked_fraction[-1]:.3f}" in text


def test_progress_true_draws_a_bar(capsys: pytest.CaptureFixture[str]) -> None:
    result = gc.simulate(SCENE, progress=True)
    assert f"{result.n_avalanches}/25" in capsys.readouterr().err
    # The bar only reads the pile: the same run without it.
    assert (gc.simulate(SCENE).crack_time == result.crack_time).all()


def test_progress_false_draws_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    gc.simulate(SCENE, progress=False)
    assert capsys.readouterr().err == ""


def test_bad_progress_is_an_error() -> None:
    with pytest.raises(ValueError, match="progress='yes' is not allowed"):
        gc.simulate(SCENE, progress="yes")  # type: ignore[arg-type]
