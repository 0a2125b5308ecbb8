"""Trade studies and Monte Carlo dispersions of a vehicle, on Dask distributed (docs/STUDIES.md).

    from solver.study import load_spec, run_study
    res = run_study(load_spec("assets/studies/example.toml"), "out/example")   # a LocalCluster, one worker a core
    res.table                     # pyarrow.Table, one row a sample, sorted by sample_id

A spec (TOML) names a base vehicle, a full-factorial trade ([[vary]]) and/or a dispersion ([[disperse]]);
`run_study` writes results.parquet, results.csv and report.md into its output folder, and `resume=True`
continues a study whose driver stopped. Sits beside solver.compare, above solver.network.
"""
from .run import StudyResult, run_study
from .spec import Disperse, Sample, StudyError, StudySpec, Vary, load_spec, parse_spec
from .store import RUN_COLUMNS, deterministic, read_table

__all__ = ["Disperse", "RUN_COLUMNS", "Sample", "StudyError", "StudyResult", "StudySpec", "Vary", "deterministic",
           "load_spec", "parse_spec", "read_table", "run_study"]
