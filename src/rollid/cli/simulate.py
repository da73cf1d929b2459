"""`rollid simulate`: a built-in test drive written to a measurement file."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.text import Text

from ..io.can import CAN_LOG_SUFFIXES, DRIVE_DBC, write_can_log
from ..io.safe_write import check_outputs, table_outputs
from ..io.writers import table_format
from ..record import InputError
from . import app, printable
from ._common import out, progress


def read_steering_series(path: Path) -> dict[str, Any]:
    """A user steering series from a CSV file: a time column ``t``/``time`` [s] and a
    steering-wheel angle column ``steer`` [rad] or ``steer_deg`` [deg]."""
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read steering series ({exc})", source=str(path)) from None
    cols = {str(c).strip().lower(): c for c in df.columns}
    tcol = cols.get("t") or cols.get("time") or cols.get("t [s]") or cols.get("time [s]")
    if tcol is None:
        raise InputError("steering series needs a time column 't' [s]", source=str(path))
    for name, factor in (("steer", 1.0), ("steer [rad]", 1.0), ("steer_rad", 1.0),
                         ("steer_deg", math.pi / 180), ("steer [deg]", math.pi / 180)):
        if name in cols:
            try:
                t = df[tcol].to_numpy(dtype=float)
                s = df[cols[name]].to_numpy(dtype=float) * factor
            except ValueError:
                raise InputError("steering series is not numeric", source=str(path)) from None
            return {"t": t, "steer": s}
    raise InputError("steering series needs a column 'steer' [rad] or 'steer_deg' [deg]",
                     source=str(path))


def read_bank_profile(path: Path) -> tuple[Any, Any]:
    """A bank profile file: distance [m] and bank [deg] columns (names ``distance`` /
    ``distance_m`` / ``s`` and ``bank`` / ``bank_deg``, or the first two columns)."""
    import numpy as np
    import pandas as pd

    from ..sim.run import check_bank_profile

    try:
        table = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the bank profile: {exc}", source=str(path)) from None
    cols = {c.strip().lower().split(" [")[0]: c for c in table.columns}
    dist = next((cols[c] for c in ("distance", "distance_m", "s") if c in cols), None)
    bank = next((cols[c] for c in ("bank", "bank_deg") if c in cols), None)
    if dist is None or bank is None:
        if table.shape[1] < 2:
            raise InputError("a bank profile needs two columns: distance [m] and bank [deg]",
                             source=str(path))
        dist, bank = table.columns[:2]
    try:
        d = table[dist].to_numpy(dtype=float)
        b = np.radians(table[bank].to_numpy(dtype=float))
    except ValueError:
        raise InputError("bank profile: distance and bank must be numbers",
                         source=str(path), channel=str(bank)) from None
    return check_bank_profile((d, b), source=str(path))


@app.command("simulate")
def simulate_cmd(
    out_path: Annotated[Path | None, typer.Option("--out", "-o", help="Output file: .csv, "
                        ".csv.gz, .parquet or .mf4 (metadata beside it as .meta.json), or "
                        "CAN frames: .blf, .asc, .log, .trc (drive.dbc beside it).")] = None,
    vehicle: Annotated[str, typer.Option(help="Built-in vehicle or a .toml parameter file.")
                       ] = "midsize_sedan",
    manoeuvre: Annotated[str, typer.Option("--manoeuvre", "--maneuver", help="Built-in "
                         "manoeuvre or a CSV steering series (t [s], steer [rad] or "
                         "steer_deg).")] = "paper",
    speed: Annotated[float, typer.Option(help="Constant speed [km/h].")] = 80.0,
    fs: Annotated[float, typer.Option(help="Logger sample rate [Hz].")] = 100.0,
    sensor: Annotated[str, typer.Option(help="Sensor preset: ideal, mems, ins.")] = "mems",
    seed: Annotated[int, typer.Option(help="Seed of the sensor noise.")] = 0,
    ay_target: Annotated[float, typer.Option("--ay-target", help="Steady-state lateral "
                         "acceleration that sets the amplitude [m/s²]; negative = right.")
                         ] = 4.0,
    duration: Annotated[float | None, typer.Option(help="Length [s] (default: the "
                        "manoeuvre's).")] = None,
    bank: Annotated[float, typer.Option("--bank", help="Road bank angle [deg], positive = "
                    "right side lower.")] = 0.0,
    bank_profile: Annotated[Path | None, typer.Option(
        "--bank-profile", help="Bank (and crown) along the road: a CSV with columns "
        "distance [m] and bank [deg] (positive = right side lower), added to --bank.")]
    = None,
    skew_ms: Annotated[float | None, typer.Option("--skew", help="Roll-rate delay relative "
                       "to a_y,m [ms].")] = None,
    jitter_ms: Annotated[float, typer.Option("--jitter", help="Time-stamp jitter RMS in the "
                         "written file [ms].")] = 0.0,
    dropout: Annotated[float, typer.Option(help="Fraction of samples lost in the written "
                       "file.")] = 0.0,
    list_all: Annotated[bool, typer.Option("--list", help="List vehicles, manoeuvres and "
                        "sensor presets, then exit.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --out file that "
                     "rollid did not write. Never replaces the vehicle or manoeuvre file.")]
    = False,
) -> None:
    """Simulate a test drive of a built-in (or your) vehicle and write what a logger records."""
    from ..sim import MANOEUVRES, SENSOR_PRESETS, list_vehicles, load_vehicle, simulate

    if list_all:
        out.print("vehicles:")
        for name in list_vehicles():
            out.print(f"  {name:16s} {load_vehicle(name).description}")
        out.print("manoeuvres:")
        for name, m in MANOEUVRES.items():
            out.print(f"  {name:16s} {m.standard}: {m.description}")
        out.print("sensor presets:")
        for name, s in SENSOR_PRESETS.items():
            out.print(f"  {name:16s} {s.description}")
        return
    if out_path is None:
        raise InputError("--out FILE is required (.csv, .csv.gz, .parquet, .mf4, .blf, "
                         ".asc, .log or .trc)")
    # Before any work: the drive replaces neither an input nor a file rollid did not write,
    # in a format rollid writes.
    inputs = [Path(x) for x in (vehicle, manoeuvre) if Path(x).is_file()]
    if out_path.suffix.lower() in CAN_LOG_SUFFIXES:
        # A CAN log is marked as rollid's by its sidecar, like a table; the DBC beside it
        # counts only when it is not already the shipped one.
        dbc = out_path.parent / "drive.dbc"
        same = dbc.is_file() and dbc.read_bytes() == DRIVE_DBC.read_bytes()
        check_outputs(inputs, table_outputs(out_path) + ([] if same else [dbc]), force=force)
    else:
        check_outputs(inputs, table_outputs(out_path), force=force)
        table_format(out_path)
    man: Any = manoeuvre
    if manoeuvre not in MANOEUVRES and (manoeuvre.lower().endswith((".csv", ".csv.gz"))
                                        or Path(manoeuvre).is_file()):
        man = read_steering_series(Path(manoeuvre))
    with progress("simulating", stages=3) as cb:
        run = simulate(vehicle, man, speed_kmh=speed, fs=fs, sensor=sensor, seed=seed,
                       ay_target=ay_target, duration=duration,
                       bank_angle=math.radians(bank),
                       bank_profile=None if bank_profile is None
                       else read_bank_profile(bank_profile),
                       skew=None if skew_ms is None else skew_ms / 1000.0, progress=cb)
    raw = {}
    if jitter_ms:
        raw["jitter"] = jitter_ms / 1000.0
    if dropout:
        raw["dropout"] = dropout
    if out_path.suffix.lower() in CAN_LOG_SUFFIXES:
        # CAN frames with the example DBC beside the log (rollid.io.can)
        files = write_can_log(run, out_path, **raw)
    else:
        files = run.write(out_path, **raw)
    eq = run.equivalent
    m = run.meta
    out.print(Text(printable(
        f"{m['vehicle']} / {m['manoeuvre']} at {m['speed_kmh']:g} km/h, "
        f"{run.record.duration:g} s at {m['fs']:g} Hz, sensor {m['sensor']['name']}, "
        f"seed {m['seed']}")))
    out.print(f"equivalent linear roll model: k1 = {eq.k1:.5g} 1/s², k2 = {eq.k2:.4g} 1/s, "
              f"k = {eq.k:.4g} rad/m (f_n = {eq.natural_frequency_hz:.3g} Hz, "
              f"ζ = {eq.damping_ratio:.3g}, {eq.roll_gradient_deg_per_g:.3g} deg/g; "
              f"J_xs = {m['J_xs']:.4g} kg·m², m_s·h_r = {m['ms_hr']:.4g} kg·m)")
    for f in files:
        out.print(Text(printable(f"wrote {f}")), soft_wrap=True)
