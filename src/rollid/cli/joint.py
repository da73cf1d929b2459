"""`rollid identify A B C --joint`: one model from several records, printed and written."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rich.table import Table
from rich.text import Text

from ..io.safe_write import write_text
from ..io.writers import jsonable
from ..numfmt import fmt
from ..record import InputError, Record
from ._common import out

_ROWS = (("k1 [1/s²]", "k1"), ("k2 [1/s]", "k2"), ("k [rad/m]", "k"),
         ("eigenfrequency f_n [Hz]", "f_n_Hz"), ("damping ratio ζ [-]", "damping_ratio"),
         ("roll gradient [deg/g]", "roll_gradient_deg_per_g"),
         ("roll gain at 1 Hz [deg/g]", "gain_1Hz_deg_per_g"),
         ("roll phase at 1 Hz [deg]", "phase_1Hz_deg"))


def joint_dict(res: Any) -> dict[str, Any]:
    """The joint identification as plain data (JSON)."""
    from ..io import model_values

    vals = model_values(res.model)
    unc = res.uncertainty or {}
    model = {**vals, **{f"{k}_ci95": unc.get(f"{k}_ci95") for _, k in _ROWS},
             "uncertainty_basis": unc.get("basis")}
    return jsonable({"schema": "rollid-joint/1", "identifiable": res.verdict,
                     "reasons": list(res.reasons), "model": model,
                     "disagreeing": list(res.disagreeing), "records": list(res.records),
                     "figures": dict(res.figures)})


def run_joint(records: list[Record], *, json_path: Path | None, offsets: str,
              skew: Any) -> None:
    from ..joint import identify_records

    if len(records) < 2:
        raise InputError("--joint needs at least two records (files or segments)")
    try:
        res = identify_records(records, offsets=offsets, skew=skew)
    except InputError as exc:
        raise InputError(f"--joint: {exc}") from None
    data = joint_dict(res)
    table = Table(title=f"joint model of {len(records)} records (output error, method 3)",
                  title_justify="left")
    table.add_column("quantity", no_wrap=True)
    table.add_column("value", justify="right", no_wrap=True)
    table.add_column("95 % interval", justify="right", no_wrap=True)
    for label, key in _ROWS:
        ci = data["model"].get(f"{key}_ci95")
        cis = "-" if not ci else f"[{fmt(ci[0], key)}, {fmt(ci[1], key)}]"
        table.add_row(Text(label), Text(fmt(data["model"].get(key), key)), Text(cis))
    out.print(table)
    per = Table(title="per record", title_justify="left")
    for col in ("record", "identifiable alone", "own k1", "own k2", "own k", "p vs others",
                "disagrees"):
        per.add_column(col, justify="left" if col == "record" else "right")
    for r in data["records"]:
        own = r.get("own_model") or {}
        per.add_row(*map(Text, (str(r["source"]), str(r["identifiable_alone"]),
                                fmt(own.get("k1"), "k1"), fmt(own.get("k2"), "k2"),
                                fmt(own.get("k"), "k"), fmt(r.get("p_value"), digits=3),
                                "YES" if r["disagrees"] else "no")))
    out.print(per)
    out.print(Text(f"  identifiable together: {res.verdict}", style="bold"), soft_wrap=True)
    for reason in res.reasons:
        out.print(Text(f"    {reason}", style="dim"), soft_wrap=True)
    if json_path is not None:
        write_text(json_path, json.dumps(data, indent=2, allow_nan=False) + "\n")
        out.print(f"wrote {json_path}")
