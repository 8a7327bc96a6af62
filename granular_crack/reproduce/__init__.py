"""The paper's figures and numbers, regenerated: ``granular-crack reproduce``.

Every figure and number of F. Slanina's "Cracking Piles of Brittle Grains"
comes from a named *experiment* (a scene), run for every seed of an
ensemble; each run is kept as an HDF5 run file in a cache folder and reused
while its scene and the package version are unchanged. :func:`reproduce`
draws the figures (from the first seed's runs) as PNG files, measures the
paper's claims on the ensembles and can write them, beside the paper's
values, as ``docs/reproduction.md``.

- :mod:`~granular_crack.reproduce.experiments`: the runs, the ensemble's seeds;
- :mod:`~granular_crack.reproduce.cache`: the run cache;
- :mod:`~granular_crack.reproduce.figures`: what each figure draws;
- :mod:`~granular_crack.reproduce.measures`: the claims (one table) and their measurement;
- :mod:`~granular_crack.reproduce.report`: the document.

``size_scale`` and ``time_scale`` shrink lattices and avalanche counts (and
the paper's time windows with them) for quick checks; the document says
which scales made it.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from granular_crack.reproduce.cache import Runs, run_experiment
from granular_crack.reproduce.experiments import SEED, SEEDS, Experiment, experiments, members
from granular_crack.reproduce.figures import FIGURES, Figure
from granular_crack.reproduce.measures import CLAIMS, Claim, Measurement, measure, verdict
from granular_crack.reproduce.report import render

__all__ = [
    "CLAIMS",
    "FIGURES",
    "SEED",
    "SEEDS",
    "Claim",
    "Experiment",
    "Figure",
    "Measurement",
    "Runs",
    "experiments",
    "measure",
    "members",
    "render",
    "reproduce",
    "run_experiment",
    "verdict",
]


def reproduce(
    figures: Iterable[str] | None = None,
    *,
    out_dir: str | Path = "out/figures",
    runs_dir: str | Path = "out/runs",
    doc: str | Path | None = None,
    size_scale: float = 1.0,
    time_scale: float = 1.0,
    n_boot: int = 200,
    fresh: bool = False,
    quiet: bool = True,
    command: str = "granular-crack reproduce",
    seeds: tuple[int, ...] = SEEDS,
) -> dict[str, Any]:
    """Draw ``figures`` (default all) into ``out_dir``; with ``doc``, also measure and write the document.

    Parameters
    ----------
    figures : iterable of str or None, optional
        Names of :data:`~granular_crack.reproduce.figures.FIGURES`; default all.
    out_dir : str or Path, optional
        Folder the PNG files are written to (created if missing).
    runs_dir : str or Path, optional
        Cache of the experiments' runs, reused when scene and version match.
    doc : str or Path or None, optional
        Where to write the Markdown document with the measured numbers (atomically);
        ``None``: figures only, nothing measured.
    size_scale, time_scale : float, optional
        Factors shrinking the lattices and the avalanche counts, for quick checks;
        1 is the paper's size.
    n_boot : int, optional
        Bootstrap resamples for the uncertainties.
    fresh : bool, optional
        Run every experiment again instead of reusing the cache.
    quiet : bool, optional
        Print nothing (else one line per run, figure and file).
    command : str, optional
        The command line the document says produced it.
    seeds : tuple of int, optional
        The ensemble the numbers are measured on (the figures use the first
        seed's runs).

    Returns
    -------
    dict of str to Any
        ``{"figures": [paths], "numbers": {...} or None}``.

    Raises
    ------
    ValueError
        An unknown figure name.
    """
    import time

    from granular_crack.figures import save_figure

    start = time.perf_counter()
    names = list(figures) if figures else list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure {unknown[0]!r}: the figures are {', '.join(FIGURES)}")
    exps = experiments(size_scale, time_scale, seeds)
    runs = Runs(exps, Path(runs_dir), fresh=fresh, quiet=quiet)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctx = {"time_scale": time_scale, "n_boot": n_boot}
    paths = []
    for name in names:
        paths.append(save_figure(FIGURES[name].draw(runs, ctx), out / f"{name}.png"))
        if not quiet:
            print(f"wrote {paths[-1]}", flush=True)
    numbers = None
    if doc is not None:
        from granular_crack.io import atomic_path

        numbers = measure(runs, exps, time_scale=time_scale, n_boot=n_boot)
        numbers["ran"] = list(runs.ran)
        numbers["runs"] = {
            name: (runs[name].wall_time, runs[name].n_avalanches, runs[name].backend) for name in exps
        }
        doc = Path(doc)
        try:
            rel = str(out.resolve().relative_to(doc.resolve().parent))
        except ValueError:
            rel = str(out.resolve())
        text = render(
            numbers,
            exps,
            command=command,
            figures_rel=rel,
            drawn=names,
            size_scale=size_scale,
            time_scale=time_scale,
            seconds=time.perf_counter() - start,
        )
        with atomic_path(doc) as tmp:
            tmp.write_text(text, encoding="utf-8")
        if not quiet:
            print(f"wrote {doc}", flush=True)
    return {"figures": paths, "numbers": numbers}
