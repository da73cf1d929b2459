"""`rollid demo`: the paper's identification drive, both methods, beside the paper."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.text import Text

from ..io.safe_write import check_outputs, write_text
from ..model import RollModel
from ..record import Record
from . import _common, app, printable
from ._common import out, print_record, print_results, progress


def demo_drive(vehicle: str, speed_kmh: float, fs: float, sensor: str, seed: int
               ) -> tuple[Record, RollModel, str]:
    """The demo's record, the true (equivalent) model and a description of where it came from."""
    from ..sim import simulate

    with progress("simulating the drive") as cb:
        run = simulate(vehicle=vehicle, manoeuvre="paper", speed_kmh=speed_kmh, fs=fs,
                       sensor=sensor, seed=seed, progress=cb)
    return run.record, run.equivalent, (f"simulated {vehicle} at {speed_kmh:g} km/h, "
                                        f"paper's manoeuvre, {sensor} sensors, seed {seed}")


@app.command("demo")
def demo_cmd(
    report: Annotated[Path, typer.Option("--report", help="Directory for the report.")]
    = Path("rollid-report"),
    no_report: Annotated[bool, typer.Option("--no-report", help="Do not write the report.")]
    = False,
    vehicle: Annotated[str, typer.Option("--vehicle", help="Built-in vehicle.")]
    = "midsize_sedan",
    speed_kmh: Annotated[float, typer.Option("--speed", help="Speed [km/h].")] = 80.0,
    fs: Annotated[float, typer.Option("--fs", help="Sample rate [Hz].")] = 100.0,
    sensor: Annotated[str, typer.Option(
        "--sensor", help="Sensor model: ideal (as the paper's simulated signals), mems "
        "(automotive IMU: noise, bias, 30 Hz band, 10 ms latency) or ins.")] = "ideal",
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the sensor noise.")] = 0,
    settle: Annotated[float | None, typer.Option(
        "--settle", help="Every error window from this many seconds after the record "
        "start (default: online estimates from each method's settle time + 2 s, the final "
        "model's roll angle over the whole record).")] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Also write JSON.")] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace an existing --json file, or write into a --report folder "
        "holding files, that rollid did not write.")] = False,
) -> None:
    """Simulate the paper's identification drive and identify it with both methods.

    Prints the results beside the true equivalent linear model and the paper's reported
    errors, and writes the report (figures and index.html) to --report.
    """
    from ..io import model_values, results_dict, results_document
    from ..report import (  # the paper's errors (§6)
        PAPER_ERROR_WINDOW,
        PAPER_FIGURES,
        report_files,
    )

    # Before any work: the outputs replace neither the vehicle file nor a file rollid did
    # not write.
    check_outputs([Path(vehicle)] if Path(vehicle).is_file() else [],
                  [] if json_path is None else [json_path],
                  folders={} if no_report else {report: report_files()}, force=force)
    rec, truth, what = demo_drive(vehicle, speed_kmh, fs, sensor, seed)
    out.print(Text.assemble(("rollid demo", "bold"), printable(f": {what}")))
    print_record(rec)
    with progress("identifying", stages=2) as cb:
        ident = _common.identifier()(rec, methods=("rls", "smo"), progress=cb)
    data = results_dict(ident, settle=settle)
    out.print("identified models beside the true equivalent linear model; errors beside the "
              "paper's (Tafner et al. 2012, §6)", highlight=False)
    print_results(data, truth=model_values(truth), paper=PAPER_FIGURES)
    out.print(f"  {PAPER_ERROR_WINDOW}; compare them with the online rows, whose window is "
              "given above", highlight=False, soft_wrap=True)
    if sensor == "ideal":
        out.print("  ideal sensors, as the paper's simulated signals; try --sensor mems for an "
                  "automotive IMU (its 10 ms latency and 30 Hz filter alone put ~0.2° between "
                  "φ̂ and the undelayed reference in the 4 Hz sweep)", highlight=False)
    if json_path is not None:
        # the dict the tables were printed from: the JSON shows the same numbers
        p = write_text(json_path, json.dumps(results_document([data]), indent=2,
                                             allow_nan=False) + "\n")
        out.print(Text(printable(f"wrote {p}")), soft_wrap=True)
    if not no_report:
        from ..report import write_report

        paths = write_report(ident, report, title="rollid demo: the paper's identification drive",
                             settle=None if settle is None else float(rec.t[0] + settle),
                             truth=truth, reference_figures=PAPER_FIGURES, force=force,
                             data=data)
        out.print(Text(printable(f"wrote {paths['index.html']}")), soft_wrap=True)
