"""The core identifiers, run on the paper's drive of each built-in car, recover the
equivalent linear parameters (the simulator's end-to-end check)."""

from __future__ import annotations

import pytest

from rollid.identify import identify_record


@pytest.mark.parametrize("name", ["compact_car", "midsize_sedan", "suv"])
def test_identifiers_recover_equivalent_parameters(paper_runs, name):
    run = paper_runs[name]
    eq = run.equivalent
    res = identify_record(run.record)
    for method in ("rls", "smo"):
        model = res[method].model
        assert model is not None, (method, res[method].reasons)
        # Ideal sensors; what remains is the vehicle's nonlinearity (digressive dampers
        # past the knee near the roll resonance, progressive springs): measured ≤1 % on
        # k1 and k, ≤3.5 % on k2.
        assert model.k1 == pytest.approx(eq.k1, rel=0.02), method
        assert model.k2 == pytest.approx(eq.k2, rel=0.05), method
        assert model.k == pytest.approx(eq.k, rel=0.03), method
