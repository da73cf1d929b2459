"""Measurement files in, results out.

Readers (CSV, .csv.gz, Parquet, MDF3/MDF4, CarMaker ERG, MATLAB .mat v5/v7.3)
turn a file into validated, uniform-rate SI :class:`~rollid.record.Record`
segments, saying in ``record.meta["notes"]`` / ``["warnings"]`` what they did
and what looks wrong.  Writers put tables (with units) and identification
results into files.  See ``docs/io.md``.
"""

from .formats import FORMATS, RawData, open_raw
from .reader import AY_MIN_STD, DEFAULT_MAX_GAP, check_excitation, read_record, read_records
from .units import known_units, parse_unit
from .writers import (
    model_values,
    results_dict,
    results_document,
    series_table,
    write_results,
    write_table,
)

__all__ = [
    "AY_MIN_STD",
    "DEFAULT_MAX_GAP",
    "FORMATS",
    "RawData",
    "check_excitation",
    "known_units",
    "model_values",
    "open_raw",
    "parse_unit",
    "read_record",
    "read_records",
    "results_dict",
    "results_document",
    "series_table",
    "write_results",
    "write_table",
]
