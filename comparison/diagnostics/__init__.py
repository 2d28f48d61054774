"""Checks that a difference is the models' and not the harness's or the timestep's:
frozen-state force parity of the two codes, timestep convergence, reproduction of a job
from its record."""
