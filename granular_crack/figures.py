"""Figures of runs with matplotlib: morphology, force and nu, P^>(s), force changes.

Each ``*_figure`` function draws into a given ``Axes`` (or a new figure) and
returns the figure, so it can be composed (``plot_run``) or saved alone.
matplotlib is imported here only, with the non-interactive ``Agg`` backend
when none is chosen, so that figures can be made on a machine without a display.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from granular_crack import analysis as an
from granular_crack.analysis.powerlaw import PAPER_WINDOWS

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from granular_crack.result import Result

__all__ = [
    "ANIMATION_FORMATS",
    "WINDOW_STYLES",
    "animate_run",
    "animation_times",
    "avalanche_figure",
    "brick_image",
    "cluster_figure",
    "crack_animation",
    "depth_figure",
    "force_changes_figure",
    "force_figure",
    "growth_image",
    "morphology_figure",
    "plot_run",
    "save_figure",
]

#: Line styles of the paper's Fig. (avalanches): P_1 dash-dotted, P_2 dotted, P_3 dashed, P_4 solid.
WINDOW_STYLES = ("-.", ":", "--", "-")


def _plt() -> Any:
    import matplotlib

    backend = matplotlib.get_backend().lower()
    # A notebook's inline backend (module://...) draws without a display: keep it.
    if backend not in ("agg", "pdf", "svg", "ps", "cairo") and not backend.startswith("module://"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _axes(ax: Axes | None, size: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is not None:
        return ax.figure, ax  # type: ignore[return-value]
    fig, new = _plt().subplots(figsize=size, layout="constrained")
    return fig, new


def _label(result: Result) -> str:
    s = result.scene
    return f"{s.width} x {s.height}, alpha = {s.alpha:g}, beta = {s.beta:g}, seed {s.seed}"


def brick_image(crack_time: np.ndarray) -> np.ndarray:
    """The crack map in the lattice's true geometry: ``(H, 2L)``, each grain two pixels wide.

    Odd rows are shifted by half a grain (one pixel); on the rotated square
    lattice rows are half a grain spacing apart, so square pixels give the
    true aspect ratio.

    Parameters
    ----------
    crack_time : ndarray of int, shape (H, L)
        The crack map (0: intact).

    Returns
    -------
    ndarray of bool, shape (H, 2L)
        True where a grain is cracked.
    """
    c = np.asarray(crack_time) > 0
    h, w = c.shape
    img = np.zeros((h, 2 * w), dtype=bool)
    img[:, 0::2] = c
    img[:, 1::2] = c
    img[1::2] = np.roll(img[1::2], 1, axis=1)
    return img


def morphology_figure(result: Result, ax: Axes | None = None, *, title: str | None = None) -> Figure:
    """Every cracked grain a black dot, on the lattice's geometry (periodic sides: x wraps).

    Parameters
    ----------
    result : Result
        A run whose crack map is a grid ``(H, L)``.
    ax : matplotlib.axes.Axes or None, default None
        Where to draw; None: a new figure.
    title : str or None, default None
        The title; None: the run's scene, avalanches and ``nu``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on.
    """
    fig, ax = _axes(ax, (8, 4.6))
    img = brick_image(result.crack_time)
    ax.imshow(img, cmap="gray_r", interpolation="nearest", vmin=0, vmax=1, aspect="equal")
    ax.set_xticks([])
    ax.set_yticks([])
    nu = float(result.cracked_fraction[-1]) if result.n_avalanches else 0.0
    ax.set_title(
        title or f"{_label(result)}\nafter {result.n_avalanches} avalanches, nu = {nu:.3f}", fontsize=9
    )
    return fig


def force_figure(
    result: Result,
    ax: Axes | None = None,
    *,
    window: an.StationaryWindow | None = None,
    t_max: int | None = None,
) -> Figure:
    """``F(t)`` (full line) and ``nu(t)`` (dashed), the stationary window shaded.

    Parameters
    ----------
    result : Result
        The run.
    ax : matplotlib.axes.Axes or None, default None
        Where to draw; None: a new figure.
    window : StationaryWindow or None, default None
        The window to mark, with its ``F_av``; None: none.
    t_max : int or None, default None
        The last avalanche shown; None: the run's last.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on.
    """
    fig, ax = _axes(ax, (8, 4))
    t = np.arange(1, result.n_avalanches + 1)
    ax.plot(t, result.force, "-", lw=0.5, color="k", label="F")
    ax.plot(t, result.cracked_fraction, "--", lw=1.2, color="tab:blue", label="nu")
    if window is not None:
        ax.axvspan(window.start, window.stop, color="tab:orange", alpha=0.12, lw=0)
        ax.hlines(
            window.force_mean,
            window.start,
            window.stop,
            color="tab:red",
            lw=1,
            label=f"F_av = {window.force_mean:.3f} +- {window.force_err:.3f}",
        )
    ax.set_xlim(0, t_max or max(result.n_avalanches, 1))
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("t (avalanches)")
    ax.set_ylabel("F, nu")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(_label(result), fontsize=9)
    return fig


def avalanche_figure(
    result: Result,
    ax: Axes | None = None,
    *,
    edges: Sequence[int] = PAPER_WINDOWS,
    fit: an.PowerLawFit | None = None,
) -> Figure:
    """``P^>(s)`` in the time windows ``(edges[l-1], edges[l]]``, log-log, the paper's line styles.

    Parameters
    ----------
    result : Result
        The run.
    ax : matplotlib.axes.Axes or None, default None
        Where to draw; None: a new figure.
    edges : sequence of int, default PAPER_WINDOWS
        Window edges in avalanche numbers.
    fit : PowerLawFit or None, default None
        A fit to draw over the last window (its tail's share of it).

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on.
    """
    fig, ax = _axes(ax, (6, 4.5))
    for j, ((lo, hi), s, p) in enumerate(an.size_distributions(result.sizes, edges)):
        ax.loglog(
            s,
            p,
            WINDOW_STYLES[j % len(WINDOW_STYLES)],
            color="k",
            lw=1.1,
            label=f"P_{j + 1}: t in ({lo}, {hi}]",
        )
    if fit is not None:
        lo_hi = f" [{fit.ci[0]:.2f}, {fit.ci[1]:.2f}]" if np.isfinite(fit.ci[0]) else ""
        # Anchor the model at the tail's share of the last window; draw it over the sizes seen.
        last = np.asarray(result.sizes[edges[-2] : edges[-1]])
        grid = np.geomspace(fit.x_min, max(int(last.max()) if last.size else 0, fit.x_min + 1), 50)
        share = (last >= fit.x_min).mean() if last.size else 1.0
        ax.loglog(
            grid,
            share * fit.model_survival(grid),
            color="tab:red",
            lw=1,
            label=f"tau = {fit.tau:.2f}{lo_hi}, s >= {fit.x_min}",
        )
    ax.set_xlabel("avalanche size s")
    ax.set_ylabel("P^>(s)")
    ax.legend(fontsize=8)
    ax.set_title(_label(result), fontsize=9)
    return fig


def force_changes_figure(result: Result, window: tuple[int, int] | None = None) -> Figure:
    """Histograms of the upward (with the exponential fit) and downward force changes.

    Parameters
    ----------
    result : Result
        The run.
    window : tuple of (int, int) or None, default None
        Inclusive avalanche numbers (:func:`~granular_crack.analysis.force_changes`); None: all.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure, one panel per sign.
    """
    plt = _plt()
    fig, (up_ax, down_ax) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    ch = an.force_changes(result.force, window)
    for ax, data, fit, name in (
        (up_ax, ch.up, ch.up_fit, "upward"),
        (down_ax, ch.down, ch.down_fit, "downward"),
    ):
        if data.size:
            bins = np.linspace(0, np.quantile(data, 0.995), 40)
            hist, edges = np.histogram(data, bins=bins, density=True)
            mid = (edges[1:] + edges[:-1]) / 2
            ax.semilogy(
                mid[hist > 0], hist[hist > 0], "o", ms=3, color="k", label=f"{name} changes ({data.size})"
            )
            ax.semilogy(
                mid,
                np.exp(-mid / fit.scale) / fit.scale,
                color="tab:red",
                lw=1,
                label=f"exponential, mean {fit.scale:.2g}, KS {fit.ks:.3f}",
            )
        ax.set_xlabel(f"|dF| ({name})")
        ax.set_ylabel("density")
        ax.legend(fontsize=8)
    fig.suptitle(f"force changes between avalanches, {_label(result)}", fontsize=9)
    return fig


def depth_figure(results: Mapping[str, Result], ax: Axes | None = None, *, bins: int = 50) -> Figure:
    """Fraction of cracked grains against depth (row / H) for several runs, averaged over ``bins`` bands.

    Parameters
    ----------
    results : mapping of str to Result
        The runs, by the label of their line.
    ax : matplotlib.axes.Axes or None, default None
        Where to draw; None: a new figure.
    bins : int, default 50
        Bands of depth averaged over.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on.
    """
    fig, ax = _axes(ax, (6, 4))
    for name, r in results.items():
        prof = an.depth_profile(r.crack_time)
        n = max(1, min(bins, prof.size))
        bands = np.array_split(np.arange(prof.size), n)
        depth = np.array([b.mean() for b in bands]) / max(prof.size - 1, 1)
        ax.plot(depth, [prof[b].mean() for b in bands], lw=1.2, label=name)
    ax.set_xlabel("depth i / (H - 1) (0: top, at the piston)")
    ax.set_ylabel("cracked fraction of the row")
    ax.legend(fontsize=8)
    return fig


def cluster_figure(results: Mapping[str, Result], ax: Axes | None = None) -> Figure:
    """``P^>(cluster size)`` of the cracked clusters for several runs.

    Parameters
    ----------
    results : mapping of str to Result
        The runs, by the label of their line.
    ax : matplotlib.axes.Axes or None, default None
        Where to draw; None: a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on.
    """
    fig, ax = _axes(ax, (6, 4))
    for name, r in results.items():
        sizes = an.cluster_sizes(an.cluster_labels(r.crack_time))
        s, p = an.survival(sizes)
        ax.loglog(s, p, lw=1, label=f"{name} ({sizes.size} clusters)")
    ax.set_xlabel("cluster size (grains)")
    ax.set_ylabel("P^>(size)")
    ax.legend(fontsize=8)
    return fig


def _note(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9)
    ax.set_axis_off()


def plot_run(result: Result, path: str | Path | None = None, *, dpi: int = 110) -> Figure:
    """One page for any run: crack map, F and nu, P^>(s) per window, depth profile.

    Parameters
    ----------
    result : Result
        The run (a run without a grid crack map gets a note in place of
        the map and the depth profile).
    path : str or path-like or None, default None
        Where to save it as PNG (:func:`save_figure`); None: not saved.
    dpi : int, default 110
        Resolution when saved.

    Returns
    -------
    matplotlib.figure.Figure
        The page (closed once saved).
    """
    plt = _plt()
    fig = plt.figure(figsize=(12, 9), layout="constrained")
    grid = fig.add_gridspec(2, 2)
    is_grid = np.ndim(result.crack_time) == 2
    if is_grid:
        morphology_figure(result, fig.add_subplot(grid[0, 0]))
    elif np.size(result.crack_time) == 0:
        _note(fig.add_subplot(grid[0, 0]), "no crack map: the scene set crack_map = false")
    else:
        _note(fig.add_subplot(grid[0, 0]), f"crack map of shape {np.shape(result.crack_time)}: not a grid")
    try:
        window = an.stationary_window(result.force, result.cracked_fraction)
    except ValueError:
        window = None
    force_figure(result, fig.add_subplot(grid[0, 1]), window=window)
    t = result.n_avalanches
    edges = [e for e in PAPER_WINDOWS if e < t] + [t] if t else [0, 1]
    avalanche_figure(result, fig.add_subplot(grid[1, 0]), edges=edges)
    ax = fig.add_subplot(grid[1, 1])
    if is_grid:
        depth_figure({"this run": result}, ax)
        ax.set_title(f"mean crack depth {an.mean_crack_depth(result.crack_time):.3f}", fontsize=9)
    else:
        _note(ax, "no depth profile: the crack map is not a grid of rows")
    if path is not None:
        save_figure(fig, path, dpi=dpi)
    return fig


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 110) -> Path:
    """Save as PNG atomically (temporary file, then rename) and close the figure.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or path-like
        The PNG file.
    dpi : int, default 110
        Resolution.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from granular_crack.io import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    _plt().close(fig)
    return path


#: The animation formats :func:`animate_run` writes, by file suffix.
ANIMATION_FORMATS = {".gif": "pillow", ".mp4": "ffmpeg"}


def ffmpeg_settings() -> dict[str, str] | None:
    """The matplotlib settings under which it can write MP4, or None where it cannot.

    ``{}`` with ``ffmpeg`` on the PATH; else, with the ``imageio-ffmpeg``
    wheel installed (the ``video`` extra), its bundled binary as
    ``animation.ffmpeg_path``; else None. The settings are meant for
    ``matplotlib.rc_context``, so that the user's own are left alone.

    Returns
    -------
    dict of str to str or None
        The ``rcParams`` to use, or None.
    """
    from matplotlib import animation

    if animation.writers.is_available("ffmpeg"):
        return {}
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    return {"animation.ffmpeg_path": imageio_ffmpeg.get_ffmpeg_exe()}


def growth_image(crack_time: np.ndarray, t: int) -> np.ndarray:
    """The crack map after avalanche ``t`` in the lattice's geometry, for :func:`animate_run`.

    Parameters
    ----------
    crack_time : ndarray of int, shape (H, W)
        The avalanche that cracked each grain (0 intact).
    t : int
        The avalanche after which to draw the pile.

    Returns
    -------
    ndarray of float64, shape (H, 2W)
        Each grain two pixels wide, odd rows shifted by
        one pixel (as :func:`brick_image`); the crack time of the grains
        cracked by avalanche ``t``, NaN for the others (drawn blank).
    """
    c = np.asarray(crack_time)
    img = np.where((c > 0) & (c <= t), c, np.nan).astype(np.float64)
    img = np.repeat(img, 2, axis=1)
    img[1::2] = np.roll(img[1::2], 1, axis=1)
    return img


def animation_times(n_avalanches: int, frames: int) -> np.ndarray:
    """The avalanches after which the frames are drawn: ``frames`` (at most T) evenly from 1 to T.

    Parameters
    ----------
    n_avalanches : int
        ``T``, the run's avalanches.
    frames : int
        How many frames are wanted.

    Returns
    -------
    ndarray of int64
        Distinct avalanche numbers, ascending, from 1 to ``T``.

    Raises
    ------
    ValueError
        A run without avalanches, or ``frames`` not an integer >= 1.
    """
    if n_avalanches < 1:
        raise ValueError("the run has no avalanches: nothing to animate")
    if not isinstance(frames, int | np.integer) or isinstance(frames, bool) or frames < 1:
        raise ValueError(f"frames={frames!r} is not allowed: frames must be an integer >= 1")
    return np.unique(np.linspace(1, n_avalanches, min(int(frames), n_avalanches)).round().astype(np.int64))


def crack_animation(result: Result, *, frames: int = 60, fps: int = 10) -> Any:
    """The crack map growing, coloured by crack time, with ``F(t)`` beside it.

    Parameters
    ----------
    result : Result
        A run with a crack map on a grid lattice (``crack_time`` of shape ``(H, W)``).
    frames : int, default 60
        How many frames (at most one per avalanche), evenly spread over the run.
    fps : int, default 10
        Frames per second when played (an integer >= 1).

    Returns
    -------
    matplotlib.animation.FuncAnimation
        The animation; ``.save(...)`` writes
        it, ``.to_jshtml()`` shows it in a notebook.

    Raises
    ------
    ValueError
        The run kept no crack map, its crack map is not a grid,
        it has no avalanches, or ``frames`` / ``fps`` are out of range.
    """
    from matplotlib.animation import FuncAnimation

    crack_time = np.asarray(result.crack_time)
    if crack_time.size == 0:
        raise ValueError("the run kept no crack map (its scene set crack_map = false): nothing to animate")
    if crack_time.ndim != 2:
        raise ValueError(f"the crack map has shape {crack_time.shape}, not a grid (H, W): nothing to animate")
    if not (isinstance(fps, int | np.integer) and not isinstance(fps, bool) and fps >= 1):
        raise ValueError(f"fps={fps!r} is not allowed: fps must be an integer >= 1")
    times = animation_times(result.n_avalanches, frames)
    n = result.n_avalanches
    plt = _plt()
    fig, (map_ax, force_ax) = plt.subplots(
        1, 2, figsize=(11, 4.2), layout="constrained", gridspec_kw={"width_ratios": [1.7, 1]}
    )
    cmap = plt.get_cmap("viridis").with_extremes(bad="white")
    image = map_ax.imshow(
        growth_image(crack_time, int(times[0])), cmap=cmap, vmin=1, vmax=max(n, 2),
        interpolation="nearest", aspect="equal",
    )  # fmt: skip
    map_ax.set_xticks([])
    map_ax.set_yticks([])
    fig.colorbar(image, ax=map_ax, shrink=0.8, label="crack time (avalanche)")
    t_all = np.arange(1, n + 1)
    force_ax.plot(t_all, result.force, lw=0.5, color="0.8")  # the whole run, for context
    (done,) = force_ax.plot([], [], lw=0.7, color="k", label="F(t)")
    (nu_line,) = force_ax.plot([], [], "--", lw=1.2, color="tab:blue", label="nu(t)")
    (now,) = force_ax.plot([], [], "o", ms=4, color="tab:red")
    force_ax.set_xlim(0, max(n, 1))
    force_ax.set_ylim(0, 1.02)
    force_ax.set_xlabel("t (avalanches)")
    force_ax.set_ylabel("F, nu")
    force_ax.legend(loc="lower right", fontsize=8)
    title = fig.suptitle("", fontsize=10)

    def draw(t: int) -> tuple[Any, ...]:
        image.set_data(growth_image(crack_time, t))
        done.set_data(t_all[:t], result.force[:t])
        nu_line.set_data(t_all[:t], result.cracked_fraction[:t])
        now.set_data([t], [result.force[t - 1]])
        title.set_text(
            f"{_label(result)}: after avalanche {t} of {n}, nu = {result.cracked_fraction[t - 1]:.3f}"
        )
        return image, done, nu_line, now, title

    draw(int(times[-1]))
    fig.canvas.draw()
    # Lay the figure out once, at its fullest frame, and keep it: constrained layout costs
    # more than the drawing itself, and a layout that moves between frames would jitter.
    fig.set_layout_engine("none")
    return FuncAnimation(fig, draw, frames=[int(t) for t in times], interval=1000.0 / fps, blit=False)


def animate_run(
    result: Result,
    path: str | Path,
    *,
    frames: int = 60,
    fps: int = 10,
    dpi: int = 100,
    progress: Any = None,
) -> Path:
    """Write :func:`crack_animation` to an MP4 (with ffmpeg) or GIF (with Pillow) file, atomically.

    MP4 uses ``ffmpeg`` on the PATH, else the one the ``imageio-ffmpeg`` wheel
    brings (the ``video`` extra; see :func:`ffmpeg_settings`).

    Parameters
    ----------
    result : Result
        The run (see :func:`crack_animation`).
    path : str or path-like
        ``*.mp4`` (needs ffmpeg, see above) or ``*.gif``.
    frames, fps : int, optional
        See :func:`crack_animation` (defaults 60 and 10).
    dpi : int, default 100
        Resolution of the frames (the figure is 11 x 4.2 inches).
    progress : callable or None, default None
        Called as ``progress(frame, total)`` after each frame is drawn.

    Returns
    -------
    pathlib.Path
        ``path``. It appears only once complete: an error or an interrupt
        leaves no file (and no half file) under that name.

    Raises
    ------
    ValueError
        A suffix other than ``.mp4`` or ``.gif``, an MP4 without
        ffmpeg, or a run :func:`crack_animation` refuses.
    FileNotFoundError
        The folder of ``path`` does not exist.
    """
    import os

    from matplotlib import animation

    from granular_crack.io import atomic_path

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise ValueError(
            f"{str(path)!r}: the suffix {path.suffix!r} is not allowed: an animation is written as "
            f"{' or '.join(ANIMATION_FORMATS)}"
        )
    writer_name = ANIMATION_FORMATS[suffix]
    rc = ffmpeg_settings() if writer_name == "ffmpeg" else {}
    if rc is None:
        raise ValueError(
            f"{str(path)!r}: writing MP4 needs ffmpeg, and it is not found: install the video extra "
            "(pip install 'granular-crack[video]', which brings ffmpeg in the imageio-ffmpeg wheel) or "
            "ffmpeg itself (e.g. apt-get install ffmpeg), or write a GIF (a .gif file) with Pillow"
        )
    if not (isinstance(dpi, int) and not isinstance(dpi, bool) and dpi >= 10):
        raise ValueError(f"dpi={dpi!r} is not allowed: dpi must be an integer >= 10")
    import matplotlib

    anim = crack_animation(result, frames=frames, fps=fps)
    try:
        # The writer finds ffmpeg through the settings, when it is made and when it runs.
        with matplotlib.rc_context(cast(Any, rc)), atomic_path(path) as tmp:
            writer = animation.writers[writer_name](fps=int(fps))
            # The writers choose the format by the file's suffix: write under the temporary
            # name plus the suffix, then move it onto the name that atomic_path renames.
            named = tmp.with_name(tmp.name + suffix)
            try:
                anim.save(named, writer=writer, dpi=dpi, progress_callback=progress)
                os.replace(named, tmp)
            finally:
                named.unlink(missing_ok=True)
    finally:
        _plt().close(anim._fig)
    return path
