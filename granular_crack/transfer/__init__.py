"""Stress-transfer rules: the interface and the scalar q-model."""

from granular_crack.transfer.base import TransferRule, stick_breaking
from granular_crack.transfer.q_model import QDistribution, QModel, UniformQ

__all__ = ["QDistribution", "QModel", "TransferRule", "UniformQ", "stick_breaking"]
