"""snncompile: compile and verify spiking control policies for neuromorphic chips and MCUs.

`import snncompile` registers the gymnasium env `snncompile/QuadGates-v0` (snncompile.quad:
gymnasium only; the env's own modules load when it is made)."""

__version__ = "0.1.0"

from snncompile import quad as _quad  # noqa: E402,F401  (registers the gymnasium id)
