"""The results JSON follows its schema, one file or many, and the schema is not vacuous."""

from __future__ import annotations

import copy
import json

import jsonschema
import pytest

from rollid.schemas import results_schema, validate_results


@pytest.fixture(scope="module")
def doc(tmp_path_factory, drive_file):
    from rollid.cli import run

    j = tmp_path_factory.mktemp("schema") / "one.json"
    assert run(["identify", str(drive_file), "--method", "rls", "--json", str(j)]) == 0
    return json.loads(j.read_text())


def test_one_file_is_a_list_of_one_record(doc) -> None:
    validate_results(doc)
    assert doc["schema"] == results_schema()["properties"]["schema"]["const"]
    assert isinstance(doc["results"], list) and len(doc["results"]) == 1


@pytest.mark.parametrize("change", [
    lambda d: d.pop("results"),
    lambda d: d["results"][0]["methods"]["rls"].pop("errors"),
    lambda d: d["results"][0]["methods"]["rls"].__setitem__("model_used", "maybe"),
    lambda d: d["results"][0]["methods"]["rls"]["errors"].__setitem__("rms_e_phi_deg", "0.1"),
    lambda d: d["results"][0].__setitem__("extra", 1),
])
def test_the_schema_rejects_a_changed_shape(doc, change) -> None:
    bad = copy.deepcopy(doc)
    change(bad)
    with pytest.raises(jsonschema.ValidationError):
        validate_results(bad)
