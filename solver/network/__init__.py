"""The layered network: grid, the one sweep loop, the solve, the Solution, and the registered arc models."""
