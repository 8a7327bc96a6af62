"""Errors that say a component broke its contract while a run was going on."""

from __future__ import annotations

__all__ = ["ComponentError"]


class ComponentError(ValueError):
    """A component (crack rule, loading protocol) broke its contract during a run.

    What it returned or wrote is not allowed: a cracked trigger, a scale that
    is not positive and finite, a threshold test's mask of the wrong shape, a
    write the method may not make. Both backends raise it alike, naming the
    component and what is allowed. It is a ``ValueError``; the command line
    reports it as an error of the component (exit status 1), not of the
    command's usage. :class:`granular_crack.crack.SelectionError` is one.
    """
