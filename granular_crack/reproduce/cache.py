"""The run cache: each experiment's run file, reused while its scene and the package version match."""

from __future__ import annotations

from pathlib import Path

from granular_crack._version import __version__
from granular_crack.reproduce.experiments import Experiment
from granular_crack.result import Result


def run_experiment(
    exp: Experiment, runs_dir: Path, *, fresh: bool = False, quiet: bool = True, ran: list[str] | None = None
) -> Result:
    """The experiment's result: from the cache if its scene and version match, else run and cache it.

    Parameters
    ----------
    exp : Experiment
        The run.
    runs_dir : Path
        The cache folder.
    fresh : bool, optional
        Run it even when the cache has it.
    quiet : bool, optional
        Show no progress.
    ran : list of str or None, optional
        If given, gets the experiment's name appended when it was run (not reused).

    Returns
    -------
    Result
        The run's result.
    """
    from granular_crack.engine import simulate
    from granular_crack.io import load, save

    path = runs_dir / f"{exp.name}.h5"
    if path.exists() and not fresh:
        try:
            cached = load(path)
        except (OSError, ValueError, KeyError):
            cached = None
        if cached is not None and cached.scene == exp.scene and cached.version == __version__:
            return cached
    if not quiet:
        s = exp.scene
        print(f"running {exp.name}: {s.width} x {s.height}, alpha={s.alpha}, beta={s.beta} ...", flush=True)
    result = simulate(exp.scene)
    if ran is not None:
        ran.append(exp.name)
    runs_dir.mkdir(parents=True, exist_ok=True)
    save(result, path)
    return result


class Runs:
    """Lazy access to the experiments' results (each run at most once).

    ``runs[name]`` is :func:`run_experiment` of ``exps[name]``, kept after the first access.

    Parameters
    ----------
    exps : dict of str to Experiment
        The experiments by name.
    runs_dir : Path
        The cache folder.
    fresh : bool
        Run each experiment again instead of reusing the cache.
    quiet : bool
        Show no progress.
    """

    def __init__(self, exps: dict[str, Experiment], runs_dir: Path, *, fresh: bool, quiet: bool) -> None:
        self.exps = exps
        self.runs_dir = runs_dir
        self.fresh = fresh
        self.quiet = quiet
        self._done: dict[str, Result] = {}
        self.ran: list[str] = []

    def __getitem__(self, name: str) -> Result:
        if name not in self._done:
            self._done[name] = run_experiment(
                self.exps[name], self.runs_dir, fresh=self.fresh, quiet=self.quiet, ran=self.ran
            )
        return self._done[name]
