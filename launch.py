#!/usr/bin/env python3
"""Entry point: `python launch.py` opens the explorer; `python launch.py solve|compare|explore --help`."""
import sys

from explorer.cli import main

if __name__ == "__main__":
    sys.exit(main())
