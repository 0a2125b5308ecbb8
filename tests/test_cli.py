"""The command line's contract: an exit code per status, --version, and the logging flags."""
from __future__ import annotations

import importlib.metadata
import json
import logging
import re
import subprocess
import sys
from pathlib import Path

import pytest

import solver
from explorer.cli import (EXIT_BAD_INPUT, EXIT_STUDY_ALL_FAILED, STATUS_EXIT, build_parser, configure_logging,
                          main)

REPO = Path(__file__).resolve().parents[1]
SMALL = ["--dynamic.layers", "30", "--dynamic.gamma_bins", "64", "--dynamic.n_controls", "7",
         "--dynamic.max_labels", "200", "--no-resim", "--quiet"]
PAPER = ["--mode", "paper", "--no-resim", "--quiet"]
PAPER_NEAR = [*PAPER, "--grid.m", "400", "--grid.n", "40", "--grid.K", "40"]    # the top layer, off the orbit
PAPER_STUCK = [*PAPER, "--grid.m", "200", "--grid.n", "20", "--grid.K", "20"]   # no label past layer 6


def _solve(tmp_path, *flags):
    rc = main(["solve", *flags, "--out", str(tmp_path)])
    return rc, json.loads((tmp_path / "solution.json").read_text())["status"]


def test_the_status_codes_are_distinct_and_zero_only_for_optimal():
    codes = list(STATUS_EXIT.values())
    assert len(set(codes)) == len(codes)
    assert [s for s, c in STATUS_EXIT.items() if c == 0] == ["optimal"]
    assert EXIT_BAD_INPUT not in codes
    assert set(solver.network.solution.STATUSES) <= set(STATUS_EXIT)


@pytest.mark.parametrize("flags, status", [
    (SMALL, "optimal"),
    ([*SMALL, "--constraints.alpha_max", "10"], "unreachable"),
    (PAPER_NEAR, "tolerance_not_met"),
    (PAPER_STUCK, "infeasible"),
])
def test_solve_exits_with_its_status_code(tmp_path, flags, status):
    rc, got = _solve(tmp_path, *flags)
    assert got == status
    assert rc == STATUS_EXIT[status]


def test_bad_input_exits_2_with_one_line(capsys):
    assert main(["solve", "--grid.K", "5000", "--mode", "paper", "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: grid.K") and "\n" not in err


def test_a_study_whose_every_sample_failed_exits_non_zero(tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text(f'[study]\nvehicle = "{(REPO / "assets/vehicles/default.toml").as_posix()}"\n\n'
                    '[[vary]]\nkey = "grid.K"\nvalues = [90000, 95000]\n')   # each in K's range, but K > grid.m
    rc = main(["study", str(spec), "--out", str(tmp_path / "out"), "--workers", "1", "--quiet"])
    assert rc == EXIT_STUDY_ALL_FAILED
    assert "every sample failed" in capsys.readouterr().err


def test_version_everywhere_is_the_same():
    out = subprocess.run([sys.executable, "launch.py", "--version"], cwd=REPO, capture_output=True, text=True,
                         timeout=120, check=True).stdout.strip()
    assert out == f"ascent-network {solver.__version__}"
    assert importlib.metadata.version("ascent-network") == solver.__version__
    assert f"## {solver.__version__}" in (REPO / "CHANGELOG.md").read_text()


@pytest.mark.parametrize("flag, level", [([], logging.WARNING), (["--verbose"], logging.DEBUG),
                                         (["--quiet"], logging.ERROR)])
def test_verbose_and_quiet_set_the_library_log_level(flag, level):
    args = build_parser().parse_args(["solve", *flag])
    try:
        configure_logging(args.verbose, args.quiet)
        for name in ("solver", "explorer"):
            assert logging.getLogger(name).getEffectiveLevel() == level
    finally:
        configure_logging()


def test_collocation_progress_goes_through_logging_not_print():
    for path in (REPO / "solver").rglob("*.py"):
        assert not re.search(r"(?<![\w.])print\(", path.read_text()), f"{path}: library code reports through logging"
