"""Consumers of the solver: the viser explorer, Rerun recordings, reports and the command line."""
