"""The scene: a declarative, validated, frozen description of one run."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import attrs

from granular_crack.parameters import Params, params_validator, to_params
from granular_crack.validation import (
    as_bool,
    as_float,
    as_int,
    at_least,
    in_interval,
    int_in,
    is_bool,
    one_of,
    optional_at_least,
)

__all__ = ["BACKENDS", "Scene"]

BACKENDS = ("numba", "reference")
_ALWAYS_SHOWN = ("width", "height", "alpha", "beta", "seed")

#: The thresholds a run can take (``w_thr``, per grain too): the model is scale-invariant
#: in the threshold, and inside this range every run is the run at threshold 1 scaled
#: (tested at both ends); beyond it loads overflow or underflow float64 (1e307 stopped
#: early with an infinite force, 5e-324 recorded forces of 0).
THRESHOLD_RANGE = (1e-300, 1e300)

#: The largest seed: scene files (TOML) and run files (HDF5) hold 64-bit signed integers.
MAX_SEED = 2**63 - 1


def as_names(value: object) -> object:
    """A list or tuple of names as a tuple; anything else is left for :func:`names` to refuse.

    Parameters
    ----------
    value : object
        The value given.

    Returns
    -------
    object
        ``tuple(value)`` for a list or tuple, else ``value``.
    """
    return tuple(value) if isinstance(value, list | tuple) else value


def names(name: str) -> Callable[[object, object, object], None]:
    """A tuple of distinct non-empty strings.

    Parameters
    ----------
    name : str
        The scene field's name, for the error message.

    Returns
    -------
    callable
        An attrs validator raising ``ValueError`` on any other value.
    """

    def check(_inst: object, _attr: object, value: object) -> None:
        if not isinstance(value, tuple):
            raise ValueError(
                f"{name}={value!r} is not allowed: {name} must be a list of distinct, non-empty names"
            )
        bad = [v for v in value if not isinstance(v, str) or not v]
        if bad or len(set(value)) != len(value):
            raise ValueError(
                f"{name}={list(value)!r} is not allowed: {name} must be a list of distinct, non-empty names"
            )

    return check


@attrs.frozen(kw_only=True)
class Scene:
    """One run of the model: lattice size, components, seed and stop rule.

    Every value is checked on construction; a bad one raises ``ValueError``
    naming the parameter, the value and what is allowed. Derive a changed
    copy with ``attrs.evolve(scene, alpha=0.5)``.

    Parameters
    ----------
    width : int
        Grains per row ``L`` (>= 3).
    height : int
        Rows ``H`` (>= 1).
    alpha : float
        Ductility, ``f -> alpha f`` on a crack, in [0, 1].
    beta : float
        Disorder, q uniform on ``((1-beta)/2, (1+beta)/2)``, in [0, 1].
    seed : int, default 0
        Seed of the run's ``numpy.random.Generator`` (PCG64), in
        ``[0, 2**63 - 1]`` (what scene and run files can store).
    threshold : float, default 1.0
        Crack threshold ``w_thr``, in ``[1e-300, 1e300]``; outside it the
        loads would overflow or underflow float64.
    tie_tol : float, default 1e-12
        Grains within ``tie_tol`` (relative) of the threshold crack
        in the same sweep, in [0, 1e-3].
    max_avalanches : int or None, default None
        Stop after this many avalanches (>= 1), or None.
    max_cracked_fraction : float or None, default None
        Stop once the cracked fraction ``nu`` reaches
        this, in (0, 1], or None. With neither limit a run goes on until
        every grain is cracked or no intact grain carries load.
    backend : {"numba", "reference"}, default "numba"
        ``"numba"`` (compiled) or ``"reference"`` (NumPy oracle).
    check_every : int or None, default None
        Debug option of the ``numba`` backend, an integer >= 1 or
        None. Every that many sweeps the incrementally updated
        stress field is compared with a full recomputation, and the run
        raises ``RuntimeError`` naming the grain and both values on any
        difference. Costs one full recomputation per check; the run is
        otherwise the same. The ``reference`` backend ignores it (it
        always recomputes the whole field).
    tolerance : float, default 0.0
        Speed against accuracy (``numba`` backend): 0 is exact; a positive
        value in [0, 1e-2] lets the incremental update drop changes of the
        stress up to ``tolerance`` times the threshold, so updates stop
        earlier below a crack. The field then
        drifts from the exact one (see ``docs/tradeoffs.md``); the
        ``reference`` backend refuses a scene that sets it.
    recompute_every : int or None, default None
        ``numba`` backend: recompute the whole field at the
        end of the first avalanche after every this many sweeps (an
        integer >= 1, or None for never), which bounds the drift of
        ``tolerance > 0``; with ``tolerance = 0`` it changes nothing but
        the time.
    precision : {"float64", "float32"}, default "float64"
        ``"float64"`` (exact) or ``"float32"``
        (``numba`` backend): the stress field and the shares are stored
        in single precision, which halves the memory traffic and lets
        rounding stop updates sooner; row totals are then conserved to
        about 1e-7 instead of 1e-15 (see ``docs/tradeoffs.md``). The
        ``reference`` backend refuses a scene that sets it.
    force_step : float, default 0.0
        ``numba`` backend: 0 is the exact extremal
        loading; a positive value in (0, 1] raises the piston in finite
        steps of that relative size (from the second avalanche on), so
        that it overshoots and several grains start an avalanche
        together (avalanches merge). The ``reference`` backend refuses a
        scene that sets it.
    snapshot_every : int or None, default None
        Keep a snapshot of the stress field (true units,
        lattice shape) after every this many avalanches, and after the
        last, in ``Result.snapshots``; None keeps none. Each
        costs ``8 N`` bytes. Exact runs only (``tolerance`` and
        ``force_step`` 0): the run is the same with or without them.
    crack_map : bool, default True
        Keep the crack map ``Result.crack_time``.
        False: the run neither writes nor stores it (``crack_time`` is
        then an empty array), for scenes that need only the avalanche
        table, e.g. the force trace; 8 bytes per grain saved.
    lattice, transfer, q_distribution, crack, loading : str or component, optional
        Component names (defaults ``"rotated-square"``, ``"q-model"``,
        ``"uniform"``, ``"threshold"``, ``"extremal"``: the paper's model),
        resolved through the plugin registry (``granular-crack plugins``
        lists them), or component objects (``crack=MyRule(alpha=0.9)``),
        used as they are (their ``*_params`` and ``scene_parameters`` do
        not apply; a scene holding an object cannot be written to a
        scene file).
    lattice_params, transfer_params, q_params, crack_params, loading_params : mapping, optional
        Each component's own parameters (default empty), a mapping of
        names to str, int, float, bool or None, stored as an immutable,
        hashable :class:`~granular_crack.parameters.Params` (a ``dict``).
        The component checks them when the scene is run, for example
        ``q_distribution="beta", q_params={"a": 2.0}``.
    record : sequence of str, default ()
        Names of recorders whose output the run file keeps besides
        the per-avalanche table and the crack map (``granular-crack
        plugins`` lists them; built-ins ``summary``, ``avalanches``,
        ``crack-map``). They run only when named here (or with ``run
        --record``).
    """

    width: int = attrs.field(converter=as_int, validator=at_least("width", 3))
    height: int = attrs.field(converter=as_int, validator=at_least("height", 1))
    alpha: float = attrs.field(converter=as_float, validator=in_interval("alpha", 0.0, 1.0))
    beta: float = attrs.field(converter=as_float, validator=in_interval("beta", 0.0, 1.0))
    seed: int = attrs.field(
        converter=as_int,
        default=0,
        validator=int_in("seed", 0, MAX_SEED, " (a 64-bit signed integer, as scene and run files store it)"),
    )
    threshold: float = attrs.field(
        converter=as_float,
        default=1.0,
        validator=in_interval("threshold", THRESHOLD_RANGE[0], THRESHOLD_RANGE[1]),
    )
    tie_tol: float = attrs.field(
        converter=as_float, default=1e-12, validator=in_interval("tie_tol", 0.0, 1e-3)
    )
    max_avalanches: int | None = attrs.field(
        converter=as_int, default=None, validator=optional_at_least("max_avalanches", 1)
    )
    max_cracked_fraction: float | None = attrs.field(
        converter=as_float,
        default=None,
        validator=in_interval("max_cracked_fraction", 0.0, 1.0, low_open=True, optional=True),
    )
    backend: str = attrs.field(default="numba", validator=one_of("backend", BACKENDS))
    check_every: int | None = attrs.field(
        converter=as_int, default=None, validator=optional_at_least("check_every", 1)
    )
    tolerance: float = attrs.field(
        converter=as_float, default=0.0, validator=in_interval("tolerance", 0.0, 1e-2)
    )
    recompute_every: int | None = attrs.field(
        converter=as_int, default=None, validator=optional_at_least("recompute_every", 1)
    )
    precision: str = attrs.field(default="float64", validator=one_of("precision", ("float64", "float32")))
    force_step: float = attrs.field(
        converter=as_float, default=0.0, validator=in_interval("force_step", 0.0, 1.0)
    )
    snapshot_every: int | None = attrs.field(
        converter=as_int, default=None, validator=optional_at_least("snapshot_every", 1)
    )
    crack_map: bool = attrs.field(default=True, converter=as_bool, validator=is_bool("crack_map"))
    # A name, or a component object (typed Any: the component modules import this one).
    lattice: Any = "rotated-square"
    transfer: Any = "q-model"
    q_distribution: Any = "uniform"
    crack: Any = "threshold"
    loading: Any = "extremal"
    lattice_params: Params = attrs.field(
        factory=Params, converter=to_params, validator=params_validator("lattice_params")
    )
    transfer_params: Params = attrs.field(
        factory=Params, converter=to_params, validator=params_validator("transfer_params")
    )
    q_params: Params = attrs.field(
        factory=Params, converter=to_params, validator=params_validator("q_params")
    )
    crack_params: Params = attrs.field(
        factory=Params, converter=to_params, validator=params_validator("crack_params")
    )
    loading_params: Params = attrs.field(
        factory=Params, converter=to_params, validator=params_validator("loading_params")
    )
    record: tuple[str, ...] = attrs.field(default=(), converter=as_names, validator=names("record"))

    def __repr__(self) -> str:
        from granular_crack._repr import call_repr, changed_fields

        # Only what differs from the defaults (the size, alpha, beta and seed always): still a valid call.
        return call_repr("Scene", changed_fields(self, always=_ALWAYS_SHOWN))

    def _repr_html_(self) -> str:
        """The scene's values; those at their defaults collapsed (notebooks)."""
        import attrs as _attrs

        from granular_crack._repr import block, changed_fields, table

        shown = changed_fields(self, always=_ALWAYS_SHOWN)
        rest = [(f.name, getattr(self, f.name)) for f in _attrs.fields(Scene) if f.name not in shown]
        return block("Scene", table(shown.items()), "defaults:" + table(rest) if rest else "")

    @property
    def n_grains(self) -> int:
        """``width * height``."""
        return self.width * self.height
