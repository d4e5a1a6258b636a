"""Lowering of trained policies to the graph IR: SB3 zips (read safely) and torch Sequentials."""

from snncompile.lower.sb3 import lower_sb3_zip
from snncompile.lower.torch_seq import lower_sequential

__all__ = ["lower_sb3_zip", "lower_sequential"]
