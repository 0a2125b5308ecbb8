"""The physical model: the problem and its schema, constants, physics, re-simulation and trajectory columns.

Nothing here knows the network method, the baselines or any consumer.
"""
