"""Loading protocols: the interface and the paper's quasi-static extremal loading."""

from granular_crack.loading.base import LoadingProtocol
from granular_crack.loading.extremal import ExtremalLoading

__all__ = ["ExtremalLoading", "LoadingProtocol"]
