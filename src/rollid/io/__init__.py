"""Measurement files in, results out.

Readers (CSV, .csv.gz, Parquet, MDF3/MDF4, CarMaker ERG, MATLAB .mat v5/v7.3)
turn a file into validated, uniform-rate SI :class:`~rollid.record.Record`
segments, saying in ``record.meta["notes"]`` / ``["warnings"]`` what they did
and what looks wrong.  Writers put tables (with units) and identification
results into files.  See ``docs/io.md``.
"""

from .._lazy import lazy_names

#: Public name -> submodule. Imported on first use (PEP 562), so that ``rollid identify``
#: and ``rollid.io.safe_write`` users do not pay for pandas or asammdf until a writer that
#: needs them runs.
_LAZY = {
    "FORMATS": "formats", "RawData": "formats", "open_raw": "formats",
    "AY_MIN_STD": "reader", "DEFAULT_MAX_GAP": "reader", "check_excitation": "reader",
    "read_record": "reader", "read_records": "reader",
    "known_units": "units", "parse_unit": "units",
    "model_values": "writers", "results_dict": "writers", "results_document": "writers",
    "series_table": "writers", "write_results": "writers", "write_table": "writers",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = lazy_names(__name__, _LAZY)
