"""Helpers of the CLI tests: results JSON read and validated against the schema."""

from __future__ import annotations


def read_results(path) -> list[dict]:
    """The records of a results JSON file, after validating it against the schema."""
    import json

    from rollid.schemas import validate_results

    doc = json.loads(path.read_text())
    validate_results(doc)
    return doc["results"]


def read_one(path) -> dict:
    """The one record of a results JSON file (validated)."""
    results = read_results(path)
    assert len(results) == 1
    return results[0]
