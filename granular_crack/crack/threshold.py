"""The paper's crack rule: a threshold, ``f -> alpha f``, and load rerouting."""

from __future__ import annotations

from typing import TYPE_CHECKING

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack.crack.base import CrackRule
from granular_crack.engine.state import forces_lost
from granular_crack.hooks import threshold_crack_hook
from granular_crack.lattice.base import LatticeGraph
from granular_crack.transfer.base import stick_breaking
from granular_crack.validation import in_interval, one_of, positive_finite

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState
    from granular_crack.engine.stream import VariateStream

#: Update orders of the threshold rule (docs/model.md, "Update order"); the
#: kernels take a schedule as its index in this tuple.
SCHEDULES = ("parallel", "sequential", "random")
_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15


@attrs.frozen
class ThresholdCrackRule(CrackRule):
    """Slanina's rule (docs/model.md, "Cracking").

    An intact grain whose stress reaches ``threshold * (1 - tie_tol)`` cracks.
    Cracking grain ``g`` multiplies the piston force of its column by
    ``alpha`` (the ductility), then for each parent of ``g``, in the
    lattice's order, moves ``g``'s share to the parent's other intact
    children in proportion to their shares (equally if those are zero); a
    parent with no other intact child redraws its split. On the rotated
    square lattice this is: left-top gets ``q = 1`` if ``(i, k-1)`` is intact,
    right-top ``q = 0`` if ``(i, k+1)`` is intact, otherwise a new ``q``.

    Parameters
    ----------
    alpha : float
        Ductility, in [0, 1].
    threshold : float, default 1.0
        ``w_thr``, finite and > 0 (stress units of the piston force).
    tie_tol : float, default 1e-12
        Relative tolerance that makes grains within rounding of the
        threshold crack together, in [0, 1e-3].
    schedule : {"parallel", "sequential", "random"}, default "parallel"
        The update order (docs/model.md, "Update order"):
        ``"parallel"`` cracks every grain at threshold in one
        sweep; ``"sequential"`` only the most loaded one (largest
        ``stress / threshold``, the lowest grain on a tie), then the
        field is updated; ``"random"`` a uniformly chosen one of them.
    """

    name = "threshold"
    scene_parameters = ("alpha", "threshold", "tie_tol")

    alpha: float = attrs.field(validator=in_interval("alpha", 0.0, 1.0))
    threshold: float = attrs.field(default=1.0, validator=positive_finite("threshold"))
    tie_tol: float = attrs.field(default=1e-12, validator=in_interval("tie_tol", 0.0, 1e-3))
    schedule: str = attrs.field(default="parallel", validator=one_of("schedule", SCHEDULES), kw_only=True)

    def thresholds(self, graph: LatticeGraph, rng: np.random.Generator) -> NDArray[np.float64]:
        """``threshold`` for every grain.

        Parameters
        ----------
        graph : LatticeGraph
            The lattice.
        rng : numpy.random.Generator
            Not used.

        Returns
        -------
        ndarray of float64, shape (N,)
            The thresholds.
        """
        return np.full(graph.n_grains, float(self.threshold))

    def at_threshold(self, state: PileState) -> NDArray[np.bool_]:
        """The intact grains whose true stress reaches ``threshold * (1 - tie_tol)``.

        Parameters
        ----------
        state : PileState
            The pile.

        Returns
        -------
        ndarray of bool, shape (N,)
            The mask.
        """
        limit = state.thresholds * (1.0 - self.tie_tol)
        return ~state.cracked & (state.scale * state.stress >= limit)

    def select(self, state: PileState, grains: NDArray[np.int64], stream: VariateStream) -> NDArray[np.int64]:
        """The grains of ``grains`` that crack in this sweep.

        ``parallel``: all. ``sequential``: the one of largest ``stress /
        threshold`` (the first, i.e. lowest, on a tie). ``random``: number
        ``choice_index(key, c, m)`` of the ``m`` (ascending), where ``c`` is the
        number of grains cracked so far in the run and ``key`` is
        :func:`choice_key` of the run's generator; a single grain needs no draw.

        Parameters
        ----------
        state : PileState
            The pile.
        grains : ndarray of int64, shape (k,)
            The grains at threshold, ascending.
        stream : VariateStream
            The run's variates.

        Returns
        -------
        ndarray of int64
            The grains that crack, ascending.
        """
        if self.schedule == "parallel" or len(grains) < 2:
            return grains
        if self.schedule == "sequential":
            j = int(np.argmax(state.stress[grains] / state.thresholds[grains]))
            return grains[j : j + 1]
        c = int(state.cracked.sum())
        j = choice_index(choice_key(stream.rng), c, len(grains))
        return grains[j : j + 1]

    def crack(self, state: PileState, grains: NDArray[np.int64], stream: VariateStream) -> None:
        """Apply ``f -> alpha f`` in each cracked grain's column and reroute its load (see the class).

        Parameters
        ----------
        state : PileState
            The pile.
        grains : ndarray of int64, shape (k,)
            The grains that crack, ascending, already marked cracked.
        stream : VariateStream
            The run's variates.
        """
        # The state applies it: plain Python on the reference backend (the oracle,
        # engine.state.crack_threshold), compiled inside the compiled engine, where a
        # subclass's crack() calling super().crack() gets it at compiled speed.
        state.crack_threshold(grains, self.alpha, stream)

    def load_lost(self, state: PileState) -> bool:
        """Whether a column force fell out of float64's range (see :meth:`CrackRule.load_lost`).

        Parameters
        ----------
        state : PileState
            The pile; its ``f`` ``(L,)`` is read.

        Returns
        -------
        bool
            True if ``0 < alpha < 1`` and some ``f`` is below float64's
            smallest normal number (:func:`~granular_crack.engine.state.forces_lost`,
            the kernels' test).
        """
        return forces_lost(state.f, self.alpha)

    def hook_parameters(self) -> tuple[float, ...]:
        """What :func:`~granular_crack.hooks.threshold_crack_hook` reads.

        Returns
        -------
        tuple of float
            ``(alpha,)``.
        """
        return (float(self.alpha),)

    # The compiled engine runs the threshold test itself and crack() as this hook (a subclass
    # that defines its own at_threshold or crack without declaring a hook gets False for that
    # one, see CrackRule.__init_subclass__).
    compiled_at_threshold = True
    crack_hook = threshold_crack_hook
    compiled_crack = True


def choice_key(rng: np.random.Generator) -> int:
    """The 64-bit key of a run's random choices of the ``random`` schedule.

    A child of the run's ``SeedSequence`` (spawn key ``(1,)`` appended): a
    function of the scene's seed alone that draws nothing from ``rng``, so the
    run's other random numbers are those of the other schedules, and a resumed
    run (whose generator is rebuilt from the seed) has the same key.

    Parameters
    ----------
    rng : numpy.random.Generator
        The run's generator (its seed sequence is read).

    Returns
    -------
    int
        The key, in ``[0, 2**64)``.
    """
    seq = rng.bit_generator.seed_seq
    if not isinstance(seq, np.random.SeedSequence):
        raise ValueError("schedule='random' needs a generator seeded through numpy.random.SeedSequence")
    child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, 1), pool_size=seq.pool_size)
    return int(child.generate_state(1, np.uint64)[0])


def choice_index(key: int, counter: int, m: int) -> int:
    """Which of ``m`` grains at threshold cracks: ``splitmix64(key, counter) mod m``.

    Output number ``counter + 1`` of Vigna's SplitMix64 generator started at
    ``key``: a counter-based draw, so the choice needs no state beyond the
    number of grains cracked so far, which every backend and every checkpoint
    already keep. The modulo's bias is below ``m / 2**64``. The twin of
    ``granular_crack._kernels.full.choice_index``.

    Parameters
    ----------
    key : int
        From :func:`choice_key`.
    counter : int
        Grains cracked so far in the run.
    m : int
        Grains at threshold, >= 1.

    Returns
    -------
    int
        An index in ``[0, m)``.
    """
    z = (key + (counter + 1) * _GOLDEN) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return (z ^ (z >> 31)) % m


def reroute(state: PileState, parent: int, edge: int, grain: int, stream: VariateStream) -> None:
    """Move ``grain``'s share of ``parent`` (edge ``edge``) to its other intact children.

    The last intact child takes ``1 - (sum of the other shares)`` so that a
    two-child split becomes exactly ``(1, 0)`` or ``(0, 1)`` (0 where rounding
    makes the others sum past 1).

    Parameters
    ----------
    state : PileState
        The pile, changed in place.
    parent : int
        The parent grain.
    edge : int
        The edge from ``parent`` to ``grain``.
    grain : int
        The cracked child.
    stream : VariateStream
        The run's variates, for a split among several children.
    """
    g_ = state.graph
    a, b = int(g_.child_ptr[parent]), int(g_.child_ptr[parent + 1])
    share = state.share
    others = [e for e in range(a, b) if g_.child_idx[e] != grain and not state.cracked[g_.child_idx[e]]]
    if not others:
        share[a:b] = stick_breaking(stream.take(b - a - 1), b - a)
        return
    moved = share[edge]
    total = sum(share[e] for e in others)
    share[edge] = 0.0
    for e in others[:-1]:
        share[e] += moved * share[e] / total if total > 0.0 else moved / len(others)
    last = others[-1]
    rest = 0.0
    for e in range(a, b):
        if e != last:
            rest += share[e]
    # Rounding can make the others sum past 1 by an ulp (three or more children): 0, as in
    # _kernels.full.reroute, never a negative share.
    share[last] = max(1.0 - rest, 0.0)
