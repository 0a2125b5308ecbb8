"""Paths of the packaged data files (vehicles, aero tables, atmosphere, texture), read with importlib.resources.

The repository's top-level `assets/` folder ships in the wheel as the package `ascent_assets`
(pyproject.toml maps it), so the files are found from any working folder, installed or editable.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

ASSETS_PACKAGE = "ascent_assets"


def assets_root() -> Path:
    """The folder holding vehicles/, aero/, atmosphere/ and the Earth texture."""
    # A wheel installs unpacked, so the package's files are plain files on disk.
    return Path(str(resources.files(ASSETS_PACKAGE)))


ASSETS = assets_root()
VEHICLES_DIR = ASSETS / "vehicles"
DEFAULT_VEHICLE = VEHICLES_DIR / "default.toml"
AERO_DIR = ASSETS / "aero"
ATMOSPHERE_DIR = ASSETS / "atmosphere"
DATA_FOLDERS = (AERO_DIR, ATMOSPHERE_DIR)    #: the packaged data tables' folders
DEFAULT_AXIAL = AERO_DIR / "aero_axial.csv"
DEFAULT_NORMAL_SLOPE = AERO_DIR / "aero_normal_slope.csv"
DEFAULT_ATMOSPHERE = ATMOSPHERE_DIR / "us1976_above_86km.csv"
EARTH_TEXTURE = ASSETS / "earth_bmng_1024.jpg"
