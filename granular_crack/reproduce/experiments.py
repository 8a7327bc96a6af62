"""The named runs behind the paper's figures and numbers, each an ensemble of seeds.

Every experiment is a scene at the paper's size (``size_scale`` and
``time_scale`` shrink lattices and avalanche counts for quick checks); each
is run for every seed of the ensemble. The first seed's run carries the
experiment's bare name (``f-9-25``) and draws the figures; the others are
``f-9-25-s2`` and so on.

The ensemble size is what this project's shared 2-core machine affords:
:data:`SEEDS`, 4 seeds by default (48 runs, about 2 minutes of CPU on an idle core;
``--seeds N`` for more). docs/reproduction.md uses 40 seeds: 480 runs, which
took 3602 s on one core of the development machine beside other work.
"""

from __future__ import annotations

import attrs

from granular_crack.scene import Scene

#: The seed whose runs draw the figures.
SEED = 1
#: The ensemble: every experiment runs for each of these seeds.
SEEDS = (1, 2, 3, 4)
#: beta values of the F_av(beta) measurement (200 x 200, alpha 0.9).
BETAS = (0.1, 0.25, 0.5, 0.75, 1.0)
#: Runs that measure nu_max go on until this cracked fraction.
NU_END = 0.99
#: Ranges of nu in which the oscillation measure is compared (the paper: pronounced at small nu).
OSC_NU_RANGES = ((0.0, 0.3), (0.3, 0.6), (0.6, 0.9))


@attrs.frozen
class Experiment:
    """A named run: the scene, what it is for, and the experiment (tag) it is a seed of.

    Attributes
    ----------
    name : str
        The run's name (:func:`run_name`).
    scene : Scene
        What it runs.
    purpose : str
        What it is for, for the report.
    tag : str
        The experiment it is one seed of.
    """

    name: str
    scene: Scene
    purpose: str
    tag: str = ""


def run_name(tag: str, seed: int) -> str:
    """The run's name: the tag for :data:`SEED`, ``tag-s<seed>`` otherwise.

    Parameters
    ----------
    tag : str
        The experiment's tag.
    seed : int
        The run's seed.

    Returns
    -------
    str
        The name.
    """
    return tag if seed == SEED else f"{tag}-s{seed}"


def experiments(
    size_scale: float = 1.0, time_scale: float = 1.0, seeds: tuple[int, ...] = SEEDS
) -> dict[str, Experiment]:
    """The runs behind the paper's figures and numbers, by name (every tag for every seed).

    Parameters
    ----------
    size_scale : float, optional
        Factor on the lattices' sizes (at least 30 grains across); 1 is the paper's.
    time_scale : float, optional
        Factor on the avalanche counts (at least 20); 1 is the paper's.
    seeds : tuple of int, optional
        The seeds of each experiment.

    Returns
    -------
    dict of str to Experiment
        Run name -> experiment.
    """

    def size(n: int) -> int:
        return max(30, round(n * size_scale))

    def steps(n: int) -> int:
        return max(20, round(n * time_scale))

    def scene(l_h: int, alpha: float, beta: float, avalanches: int | None, seed: int) -> Scene:
        return Scene(
            width=size(l_h),
            height=size(l_h),
            alpha=alpha,
            beta=beta,
            seed=seed,
            max_avalanches=steps(avalanches) if avalanches else None,
            max_cracked_fraction=None if avalanches else NU_END,
        )

    tags: list[tuple[str, tuple[int, float, float, int | None], str]] = [
        ("m-9-25", (500, 0.9, 0.25, 5000), "morphology (Fig. 1), P^>(s) and tau (Fig. 7)"),
        ("m-9-5", (500, 0.9, 0.5, 5000), "morphology (Fig. 2)"),
        ("m-9-1", (500, 0.9, 0.1, 5000), "morphology (Fig. 3)"),
        ("m-5-5", (500, 0.5, 0.5, 10000), "morphology (Fig. 4)"),
        ("a-9-100", (500, 0.9, 1.0, 5000), "P^>(s) at beta = 1 (near-exponential)"),
        ("f-1-25", (200, 0.1, 0.25, None), "F and nu (Fig. 6), oscillations, nu_max"),
        ("f-3-25", (200, 0.3, 0.25, None), "oscillations at alpha = 0.3, nu_max"),
    ]
    for beta in BETAS:
        purpose = "F_av(beta), nu_max" + (", F and nu (Fig. 5), force changes" if beta == 0.25 else "")
        tags.append((f"f-9-{round(beta * 100)}", (200, 0.9, beta, None), purpose))
    out = {}
    for seed in seeds:
        for tag, (l_h, alpha, beta, avalanches), purpose in tags:
            name = run_name(tag, seed)
            out[name] = Experiment(name, scene(l_h, alpha, beta, avalanches, seed), purpose, tag)
    return out


def members(exps: dict[str, Experiment], tag: str) -> list[str]:
    """The names of an experiment's runs, one per seed, in seed order.

    Parameters
    ----------
    exps : dict of str to Experiment
        The runs by name, as :func:`experiments` gives them.
    tag : str
        The experiment's tag.

    Returns
    -------
    list of str
        The run names.
    """
    return [name for name, e in exps.items() if e.tag == tag]
