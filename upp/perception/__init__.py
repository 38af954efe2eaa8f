"""Perception trained with the simulator's privileged state: the block detector's training and evaluation."""
