"""Crack rules: the interface and the paper's threshold rule."""

from granular_crack.crack.base import CrackRule, SelectionError
from granular_crack.crack.threshold import ThresholdCrackRule

__all__ = ["CrackRule", "SelectionError", "ThresholdCrackRule"]
