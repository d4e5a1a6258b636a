"""Actor-critic policies for SB3: the paper's spiking networks and the ANN baseline."""
