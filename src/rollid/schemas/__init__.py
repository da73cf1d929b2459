"""JSON Schemas of what rollid writes (``results.schema.json``: the ``--json`` output)."""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

__all__ = ["results_schema", "validate_results"]


def results_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of :func:`rollid.io.results_document`."""
    text = resources.files(__name__).joinpath("results.schema.json").read_text("utf-8")
    return json.loads(text)


def validate_results(document: Any) -> None:
    """Raise ``jsonschema.ValidationError`` unless ``document`` follows the schema."""
    import jsonschema

    jsonschema.validate(document, results_schema(),
                        cls=jsonschema.Draft202012Validator)
