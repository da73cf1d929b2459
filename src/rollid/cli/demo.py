"""`rollid demo`: the paper's identification drive, both methods, beside the paper."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Annotated, Any

import typer

from ..model import RollModel
from ..record import Record
from . import _common, app
from ._common import out, print_record, print_results, progress

#: The linear plant of the feasibility study (SPEC §7), used until the simulator exists.
FALLBACK_PLANT = RollModel(k1=200.0, k2=12.0, k=1.4)


def demo_drive(vehicle: str, speed_kmh: float, fs: float, sensor: str, seed: int
               ) -> tuple[Record, RollModel, str]:
    """The demo's record, the true (equivalent) model and a description of where it came from.

    Uses ``rollid.sim.simulate`` (a multibody car on the paper's manoeuvre); where that
    is not available, a linear plant driven like the paper (noise-free), and says so.
    """
    try:
        from ..sim import simulate
    except ImportError:
        simulate = None
    if simulate is not None:
        kw: dict[str, Any] = dict(vehicle=vehicle, manoeuvre="paper", speed_kmh=speed_kmh,
                                  fs=fs, sensor=sensor, seed=seed)
        with progress("simulating the drive") as cb:
            if "progress" in inspect.signature(simulate).parameters:
                kw["progress"] = cb
            run = simulate(**kw)
        return run.record, run.equivalent, (f"simulated {vehicle} at {speed_kmh:g} km/h, "
                                            f"paper's manoeuvre, {sensor} sensors, seed {seed}")
    from ..testing import linear_drive

    d = linear_drive(FALLBACK_PLANT, fs=fs)
    rec = Record(t=d.t, ay=d.ay, roll_rate=d.roll_rate, roll_angle=d.roll_angle,
                 source="linear plant (rollid.sim not available yet)",
                 channels={"t": "t", "ay": "ay", "roll_rate": "roll_rate",
                           "roll_angle": "roll_angle"},
                 units={"t": "s", "ay": "m/s^2", "roll_rate": "rad/s", "roll_angle": "rad"},
                 meta={"notes": ["the vehicle simulator is not available: a noise-free linear "
                                 f"plant k1={FALLBACK_PLANT.k1:g}, k2={FALLBACK_PLANT.k2:g}, "
                                 f"k={FALLBACK_PLANT.k:g} on a paper-like a_y,m stands in"]})
    return rec, FALLBACK_PLANT, "linear plant (the vehicle simulator is not available yet)"


def truth_values(model: RollModel) -> dict[str, Any]:
    """The true model's characteristic values under the keys of the results table."""
    gain = float(model.gain_deg_per_g(1.0))
    _, phase = model.gain_phase(1.0)
    return {"k1": model.k1, "k2": model.k2, "k": model.k, "f_n_Hz": model.natural_frequency_hz,
            "damping_ratio": model.damping_ratio,
            "roll_gradient_deg_per_g": model.roll_gradient_deg_per_g,
            "roll_gradient_deg_per_ms2": model.roll_gradient_deg_per_ms2,
            "gain_1Hz_deg_per_g": gain, "phase_1Hz_deg": float(phase)}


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
    sensor: Annotated[str, typer.Option("--sensor", help="Sensor model (noise, bias).")]
    = "mems",
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the sensor noise.")] = 0,
    settle: Annotated[float | None, typer.Option(
        "--settle", help="Error figures from this many seconds after the start.")] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Also write JSON.")] = None,
) -> None:
    """Simulate the paper's identification drive and identify it with both methods.

    Prints the results beside the true equivalent linear model and the paper's reported
    errors, and writes the report (figures and index.html) to --report.
    """
    from ..io import results_dict, write_results
    from ..report import PAPER_FIGURES  # the paper's reported errors (§6)

    rec, truth, what = demo_drive(vehicle, speed_kmh, fs, sensor, seed)
    out.print(f"[bold]rollid demo[/]: {what}", highlight=False)
    print_record(rec)
    with progress("identifying", stages=2) as cb:
        ident = _common.identifier()(rec, methods=("rls", "smo"), progress=cb)
    data = results_dict(ident, settle=settle)
    out.print("identified models beside the true equivalent linear model; errors beside the "
              "paper's (Tafner et al. 2012, §6)", highlight=False)
    print_results(data, truth=truth_values(truth), paper=PAPER_FIGURES)
    if json_path is not None:
        for p in write_results(ident, json_path, settle=settle):
            out.print(f"wrote {p}", highlight=False)
    if not no_report:
        from ..report import write_report

        paths = write_report(ident, report, title="rollid demo: the paper's identification drive",
                             settle=None if settle is None else float(rec.t[0] + settle),
                             truth=truth, reference_figures=PAPER_FIGURES)
        out.print(f"wrote {paths['index.html']}", highlight=False)
