"""Data files of ascent-network, installed as the package `ascent_assets` (see solver/model/resources.py)."""
