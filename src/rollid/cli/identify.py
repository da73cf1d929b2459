"""`rollid identify FILE...`: read measurement files, identify, print, write results."""

from __future__ import annotations

import inspect
import json
import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, NamedTuple

import typer
from rich.text import Text

from ..io.orientation import FLIPPABLE, apply_flips, apply_imu_frame
from ..io.safe_write import check_outputs, table_outputs, write_text
from ..record import InputError
from . import EXIT_INPUT, _common, app, error_message, printable
from ._common import (
    err,
    numbered,
    out,
    parse_units,
    print_record,
    print_results,
    progress,
)


class Method(StrEnum):
    rls = "rls"
    smo = "smo"
    oe = "oe"
    all = "all"


class OnGap(StrEnum):
    split = "split"
    bridge = "bridge"
    error = "error"


class Frame(StrEnum):
    body = "body"
    road = "road"


class Config(StrEnum):
    default = "default"
    paper = "paper"


class Offsets(StrEnum):
    standstill = "standstill"
    none = "none"


class BankMode(StrEnum):
    auto = "auto"
    off = "off"


class RefFrame(StrEnum):
    road = "road"
    horizontal = "horizontal"


class Forgetting(StrEnum):
    bounded_gain = "bounded-gain"
    variable = "variable"
    constant = "constant"


def parse_skew(text: str | None) -> None | str | float:
    """``--skew``: "auto" (default), 0 (off) or a delay in ms -> identify_record's ``skew``
    [s]."""
    if text is None or text.strip().lower() == "auto":
        return "auto"
    try:
        ms = float(text)
    except ValueError:
        raise InputError(f"--skew must be 'auto' or a delay in ms (a_y late by it), got "
                         f"'{text}'") from None
    if not (math.isfinite(ms) and abs(ms) <= 1000.0):
        raise InputError(f"--skew must be within ±1000 ms, got {text}")
    return ms / 1000.0


def method_settings(forgetting: str | None, lam: float | None, rate: float | None,
                    observer_k: str | None) -> tuple[dict[str, Any], float | str]:
    """The CLI's method options as identify_record's ``rls=`` settings and ``k=``."""
    rls: dict[str, Any] = {}
    if forgetting is not None:
        rls["forgetting"] = forgetting
    if lam is not None:
        if not 0 < lam <= 1:
            raise InputError(f"--lambda must be in (0, 1], got {lam}")
        rls["lam"] = lam
    if rate is not None:
        if not rate > 0:
            raise InputError(f"--rate must be a positive sample rate in Hz, got {rate}")
        rls["identify_fs"] = rate
    k: float | str = "rls"
    if observer_k is not None:
        text = observer_k.strip().lower()
        if text in ("rls-online", "rls_online"):
            k = "rls-online"
        elif text not in ("rls", "from-rls", "from_rls"):
            try:
                k = float(text)
            except ValueError:
                raise InputError(f"--observer-k must be a number [rad/m], 'rls' or "
                                 f"'rls-online', got '{observer_k}'") from None
            if not (k > 0 and math.isfinite(k)):
                raise InputError(f"--observer-k must be positive [rad/m], got {observer_k}")
    return rls, k


def report_folder(report: Path, stem: str, i: int, n: int) -> Path:
    """The report folder of the i-th of n results (``report`` itself when n == 1)."""
    return report if n == 1 else report / f"{stem}-{i + 1}"


def planned_outputs(stems: list[str], json_path: Path | None,
                    series_path: Path | None, report: Path | None
                    ) -> tuple[list[Path], dict[Path, list[str]]]:
    """Every file ``identify`` writes for results named ``stems``, and its report folders,
    as :func:`rollid.io.safe_write.check_outputs` takes them."""
    n = len(stems)
    outputs: list[Path] = []
    if json_path is not None:
        outputs.append(json_path)
    if series_path is not None:
        for i in range(n):
            outputs += table_outputs(numbered(series_path, i, n))
    if report is None:
        return outputs, {}
    from ..report import report_files  # matplotlib: only when a report is asked for

    return outputs, {report_folder(report, stem, i, n): report_files()
                     for i, stem in enumerate(stems)}


class Options(NamedTuple):
    """The options ``identify`` and ``batch`` share, checked, as the library's keywords."""

    read: dict[str, Any]       # read_records(path, **read)
    imu_frame: str | None      # apply_imu_frame(record, imu_frame)
    flip: list[str] | None     # apply_flips(record, flip), after the IMU frame
    longest: bool              # only the longest segment of a file
    identify: dict[str, Any]   # identify_record(record, **identify)
    results: dict[str, Any]    # results_dict(identification, **results)


def shared_options(
    *, time: str | None, ay: str | None, roll_rate: str | None, roll_angle: str | None,
    speed: str | None, steer: str | None, yaw_rate: str | None, ax: str | None, bank: str,
    imu_height: float | None, reference_frame: str, unit: list[str] | None, ay_frame: str,
    imu_frame: str | None,
    flip: list[str] | None, skew: str | None, time_base: str, offsets: str, check: bool,
    windows: float | None, fs: float | None, on_gap: str, max_gap: float, longest: bool,
    method: str, config: str, forgetting: str | None, lam: float | None, rate: float | None,
    observer_k: str | None, k1_nominal: float | None, k2_nominal: float | None,
    j_xs: float | None, m_s: float | None, settle: float | None,
) -> Options:
    """Check the shared options (named as ``identify_cmd``'s parameters) and turn them into
    the keywords of read_records, identify_record and results_dict; raises InputError."""
    units = parse_units(unit)
    skew_s = parse_skew(skew)
    if imu_height is not None:
        from ..road import check_imu_height  # (road imports scipy.signal: only when needed)

        check_imu_height(imu_height)   # here too, so that batch refuses it before any work
    rls, k = method_settings(None if forgetting is None else str(forgetting), lam, rate,
                             observer_k)
    if j_xs is not None and not j_xs > 0:
        raise InputError(f"--J-xs must be a positive roll inertia in kg m^2, got {j_xs}")
    if m_s is not None and j_xs is None:
        raise InputError("--m-s needs --J-xs as well")
    if windows is not None:
        from ..policy import DEFAULT_POLICY

        # A verdict fits the roll gradient on blocks of block_s: a shorter window holds none.
        block = DEFAULT_POLICY.block_s
        if not (math.isfinite(windows) and windows >= block):
            raise InputError(f"--windows {windows:g}: a window must be at least {block:g} s "
                             "(one block of the gradient fit)")
    if str(time_base) not in ("ay", "roll_rate"):
        raise InputError(f"--time-base must be ay or roll_rate, got {time_base!r}")
    for role in flip or []:   # checked here too, so that batch refuses it before any work
        if role.strip().lower().replace("-", "_") not in FLIPPABLE:
            raise InputError(f"--flip wants one of {', '.join(FLIPPABLE)}, got '{role}'")
    smo: dict[str, Any] = {}
    for flag, name, val in (("--k1-nominal", "k1_nominal", k1_nominal),
                            ("--k2-nominal", "k2_nominal", k2_nominal)):
        if val is not None:
            if not (val > 0 and math.isfinite(val)):
                raise InputError(f"{flag} must be positive, got {val}")
            smo[name] = val
    methods = ("rls", "smo", "oe") if method == Method.all else (str(method),)
    return Options(
        read={"time": time, "ay": ay, "roll_rate": roll_rate, "roll_angle": roll_angle,
              "speed": speed, "steer": steer, "yaw_rate": yaw_rate, "ax": ax, "units": units,
              "ay_frame": str(ay_frame), "fs": fs, "on_gap": str(on_gap), "max_gap": max_gap},
        imu_frame=imu_frame, flip=list(flip) if flip else None, longest=longest,
        identify={"methods": methods, "config": str(config), "rls": rls or None,
                  "smo": smo or None, "k": k, "check": check, "windows": windows,
                  "offsets": str(offsets), "skew": skew_s, "time_base": str(time_base),
                  "bank": str(bank),
                  "reference_frame": str(reference_frame), "imu_height": imu_height},
        results={"settle": settle, "J_xs": j_xs, "m_s": m_s})


#: The names of identify_cmd's parameters that shared_options takes (batch has them too).
SHARED = tuple(inspect.signature(shared_options).parameters)


def identify_files(files: list[Path], opts: Options, *, joint: bool, keep: bool
                   ) -> tuple[list[tuple[Any, dict[str, Any]]], list[Any], int]:
    """Read and identify every segment of every file, printing each table as it comes.

    Returns (results, records kept for --joint, files that could not be read); a result is
    (identification or None, its results dict): the per-sample series are kept only when
    ``keep`` (--series, --report), so that a long run over many files holds one record at
    a time.  With one file a read error is raised; with several it is printed and counted.
    """
    from ..io import read_records

    results: list[tuple[Any, dict[str, Any]]] = []
    joint_records: list[Any] = []
    failed = 0
    for path in files:
        try:
            recs = read_records(path, **opts.read)
        except InputError as exc:
            if len(files) == 1:
                raise
            err.print(Text(error_message(exc), style="bold red"))
            failed += 1
            continue
        if opts.longest and len(recs) > 1:
            best = max(recs, key=lambda r: r.duration)
            best.meta["notes"].append(f"--longest: segment {best.meta['segment'] + 1} of "
                                      f"{len(recs)} kept")
            recs = [best]
        # imported once a file has been read: a refused file exits without them
        identify_record = _common.identifier()
        from ..io import results_dict
        for rec in recs:
            rec = apply_flips(apply_imu_frame(rec, opts.imu_frame), opts.flip)
            print_record(rec)
            if joint:
                joint_records.append(rec)
                continue
            with progress(f"identifying {path.name}",
                          stages=len(opts.identify["methods"]) + 2) as cb:
                ident = identify_record(rec, **opts.identify, progress=cb)
            data = results_dict(ident, **opts.results)
            print_results(data)
            out.print()
            results.append((ident if keep else None, data))
            del ident
    return results, joint_records, failed


def write_outputs(results: list[tuple[Any, dict[str, Any]]], files: list[Path], *,
                  json_path: Path | None, series_path: Path | None, report: Path | None,
                  settle: float | None, force: bool) -> list[Path]:
    """Write the JSON, series and report outputs of ``results``; return the files written.

    The outputs are checked again now that the segments are known (a file of several
    segments gives numbered series and report folders).
    """
    from ..io import results_document, write_results

    n = len(results)
    written: list[Path] = []
    if n:
        outs, folders = planned_outputs([Path(data["source"]).stem for _, data in results],
                                        json_path, series_path, report)
        check_outputs(files, outs, folders=folders, force=force)
    if json_path is not None and n:
        # the very dicts the tables were printed from: one computation, three outputs
        written.append(write_text(json_path, json.dumps(
            results_document([d for _, d in results]), indent=2, allow_nan=False) + "\n"))
    if series_path is not None:
        for i, (ident, _) in enumerate(results):
            written += write_results(ident, series_path=numbered(series_path, i, n))
    if report is not None:
        from ..report import write_report

        for i, (ident, data) in enumerate(results):
            rec = ident.record
            d = report_folder(report, Path(rec.source).stem, i, n)
            paths = write_report(ident, d, title=f"rollid: {Path(rec.source).name}",
                                 settle=None if settle is None else float(rec.t[0] + settle),
                                 force=force, data=data)
            written.append(paths["index.html"])
    return written


@app.command("identify")
def identify_cmd(
    files: Annotated[list[Path], typer.Argument(help="Measurement files: CSV (.csv, .csv.gz), "
                                                "Parquet, MDF (.mf4, .mdf, .dat), CarMaker "
                                                ".erg, MATLAB .mat.", show_default=False)],
    time: Annotated[str | None, typer.Option("--time", help="Time channel.")] = None,
    ay: Annotated[str | None, typer.Option(
        "--ay", help="Lateral acceleration channel (a leading '-' flips its sign).")] = None,
    roll_rate: Annotated[str | None, typer.Option("--roll-rate", help="Roll rate channel.")]
    = None,
    roll_angle: Annotated[str | None, typer.Option(
        "--roll-angle", help="Reference roll angle channel (for the error figures).")] = None,
    speed: Annotated[str | None, typer.Option("--speed", help="Speed channel.")] = None,
    steer: Annotated[str | None, typer.Option("--steer", help="Steering angle channel.")]
    = None,
    yaw_rate: Annotated[str | None, typer.Option(
        "--yaw-rate", help="Yaw rate channel (with --speed: road bank and the roll angle to "
        "the horizontal).")] = None,
    ax: Annotated[str | None, typer.Option(
        "--ax", help="Longitudinal acceleration channel, chassis-fixed (pitch for the roll "
        "to the horizontal).")] = None,
    bank: Annotated[BankMode, typer.Option(
        "--bank", help="auto: with speed and yaw rate, estimate the road bank and take its "
        "rate out of the roll rate; off: treat the road as flat.")] = BankMode.auto,
    imu_height: Annotated[float | None, typer.Option(
        "--imu-height", help="Height [m] of the accelerometer above the roll axis: a_y is "
        "moved to the roll axis (a_y + h*roll acceleration) so k1, k2, k are the axis's.")]
    = None,
    reference_frame: Annotated[RefFrame, typer.Option(
        "--reference-frame", help="The reference roll angle is relative to the road (a "
        "simulator's body roll) or to the horizontal (an INS: body roll plus bank).")]
    = RefFrame.road,
    unit: Annotated[list[str] | None, typer.Option(
        "--unit", help="ROLE=UNIT, overriding the file (repeatable), e.g. roll_rate=deg/s, "
        "ay=g, roll_angle=deg314 (degrees x 3.14/180).")] = None,
    ay_frame: Annotated[Frame, typer.Option(
        "--ay-frame", help="body: chassis-fixed sensor (includes g*sin(phi)); road: "
        "gravity-compensated.")] = Frame.body,
    imu_frame: Annotated[str | None, typer.Option(
        "--imu-frame", help="Axes of the sensor the a_y and roll-rate channels come from, as "
        "the directions of its x, y, z (F/B, L/R, U/D), e.g. FRD for a phone or aerospace "
        "IMU; converted to ISO 8855 (FLU) and said so.")] = None,
    flip: Annotated[list[str] | None, typer.Option(
        "--flip", help="Negate a channel whose sign convention differs from ISO 8855 "
        "(repeatable): ay, roll_rate or roll_angle.")] = None,
    skew: Annotated[str | None, typer.Option(
        "--skew", help="Channel timing: 'auto' (default) estimates the delay of a_y behind "
        "the roll rate and compensates it when the data can tell it and it is at least "
        "3 ms; 0 turns that off; a number compensates that delay [ms].")] = None,
    time_base: Annotated[str, typer.Option(
        "--time-base", help="Which channel keeps its time stamps when a skew is "
        "compensated: ay (default; the roll rate is moved, outputs stay on a_y's and the "
        "reference's stamps) or roll_rate.")] = "ay",
    offsets: Annotated[Offsets, typer.Option(
        "--offsets", help="standstill: take sensor offsets at standstill (from the speed "
        "channel) and a roll-rate bias otherwise; none: leave the signals as read.")]
    = Offsets.standstill,
    check: Annotated[bool, typer.Option(
        "--check/--no-check", help="Decide what the record identifies (dynamic | gradient | "
        "none) and accept a dynamic model only if it beats the static one on held-out "
        "data; --no-check trusts the estimators as the paper does.")] = True,
    windows: Annotated[float | None, typer.Option(
        "--windows", help="Also give the verdict online, on sliding windows of this many "
        "seconds (each known at its window's end).")] = None,
    fs: Annotated[float | None, typer.Option(
        "--fs", help="Resample the file to this rate [Hz] when reading.")] = None,
    on_gap: Annotated[OnGap, typer.Option(
        "--on-gap", help="Gaps longer than --max-gap: split into segments, bridge, or error.")]
    = OnGap.split,
    max_gap: Annotated[float, typer.Option(
        "--max-gap", help="Longest gap [s] bridged by interpolation.")] = 0.1,
    longest: Annotated[bool, typer.Option(
        "--longest", help="Only the longest segment of each file.")] = False,
    method: Annotated[Method, typer.Option("--method", help="Which identifier(s).")]
    = Method.all,
    config: Annotated[Config, typer.Option(
        "--config", help="default: the most accurate set-up; paper: the recipe as printed in "
        "the paper.")] = Config.default,
    forgetting: Annotated[Forgetting | None, typer.Option(
        "--forgetting", help="RLS forgetting: bounded-gain (default), variable or constant.")]
    = None,
    lam: Annotated[float | None, typer.Option(
        "--lambda", help="RLS forgetting factor (the lower bound of the adaptive ones).")]
    = None,
    rate: Annotated[float | None, typer.Option(
        "--rate", help="Sample rate [Hz] RLS identifies at (filtered and decimated to it; "
        "default 100).")] = None,
    observer_k: Annotated[str | None, typer.Option(
        "--observer-k", help="k [rad/m] for the observer: a value; 'rls' (default): Method "
        "1's final estimate (that observer run is then not causal); 'rls-online': Method 1's "
        "estimate as it evolves (causal).")] = None,
    k1_nominal: Annotated[float | None, typer.Option(
        "--k1-nominal", help="Observer's nominal k1 [1/s^2] (default: a car with f_n 1.5 Hz).")]
    = None,
    k2_nominal: Annotated[float | None, typer.Option(
        "--k2-nominal", help="Observer's nominal k2 [1/s] (default: damping ratio 0.3).")]
    = None,
    j_xs: Annotated[float | None, typer.Option(
        "--J-xs", "--jxs", help="Roll inertia J_xs [kg m^2], for physical values.")] = None,
    m_s: Annotated[float | None, typer.Option(
        "--m-s", "--ms", help="Sprung mass m_s [kg], for the roll lever h_r.")] = None,
    settle: Annotated[float | None, typer.Option(
        "--settle", help="Every error window from this many seconds after the record "
        "start (default: online estimates from each method's settle time + 2 s, the final "
        "model's roll angle over the whole record).")] = None,
    json_path: Annotated[Path | None, typer.Option(
        "--json", help="Write the results as JSON.")] = None,
    series_path: Annotated[Path | None, typer.Option(
        "--series", help="Write the time series (CSV, .csv.gz or Parquet).")] = None,
    report: Annotated[Path | None, typer.Option(
        "--report", help="Write figures and an HTML report into this directory.")] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace existing output files (and write into report folders "
        "holding files) that rollid did not write. Outputs never replace inputs.")] = False,
    joint: Annotated[bool, typer.Option(
        "--joint", help="One model from all the records together (Method 3: shared k1, k2, "
        "k; each record its own initial state and offsets); verdict for the combination "
        "and per record, and which record disagrees.")] = False,
) -> None:
    """Identify the roll dynamics from measurement files and print a table per file.

    Channels are found by built-in names (CarMaker, INS, IMU, rollid's own) unless
    given; units come from the file, else --unit, else an assumption that is printed.
    """
    if series_path is not None and not series_path.name.lower().endswith(
            (".csv", ".csv.gz", ".parquet", ".pq")):
        raise InputError(f"{series_path}: --series must end in .csv, .csv.gz or .parquet")
    # the options `rollid batch` shares, checked once, as the library's keywords
    opts = shared_options(**{n: v for n, v in locals().items() if n in SHARED})
    # Before any work: no output may replace an input, another output or someone's file.
    # Segments are not known yet (one result per file assumed); checked again at the end.
    outs, folders = planned_outputs([Path(f).stem for f in files], json_path, series_path,
                                    report)
    check_outputs(files, outs, folders=folders, force=force)
    keep = series_path is not None or report is not None
    results, joint_records, failed = identify_files(files, opts, joint=joint, keep=keep)
    if joint:
        from .joint import run_joint

        run_joint(joint_records, json_path=json_path, offsets=opts.identify["offsets"],
                  skew=opts.identify["skew"])
        return
    written = write_outputs(results, files, json_path=json_path, series_path=series_path,
                            report=report, settle=settle, force=force)
    for p in written:
        out.print(Text(printable(f"wrote {p}")), soft_wrap=True)
    if failed:
        raise typer.Exit(EXIT_INPUT)
