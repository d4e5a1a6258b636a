"""snncompile: compile and verify spiking control policies for neuromorphic chips and MCUs."""

__version__ = "0.1.0"
