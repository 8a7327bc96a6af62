"""More q distributions for granular-crack: symmetric Beta(a, a), two-point and triangular."""

from granular_crack_qlaws.laws import BetaQ, TriangularQ, TwoPointQ

__all__ = ["BetaQ", "TriangularQ", "TwoPointQ"]
__version__ = "0.1.0"
