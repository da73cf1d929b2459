"""What an identification returns: plain values that pickle.

:class:`MethodResult` is one method's answer on one record (final model,
validity and reasons, parameter histories, roll-angle series);
:class:`Identification` holds one per method together with the record.
:func:`error_figures` compares a roll-angle estimate with a reference.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .model import G, RollModel
from .policy import DEFAULT_POLICY
from .record import Record

__all__ = ["ErrorFigures", "Identification", "Lazy", "MethodResult", "constant_series",
           "error_figures", "roll_settle_time", "settle_time", "settle_times", "stack_rows"]

# The settle time has one definition (``settle_times``), with the band and error of the
# policy; these names are the default policy's values, kept for callers that quote them.
SETTLE_BAND = DEFAULT_POLICY.settle_band
SETTLE_ROLL_ERROR = DEFAULT_POLICY.settle_roll_error
#: Error figures start this long after the settle time [s]: the roll-angle estimate carries
#: the pre-settle parameters for a few roll time constants (1/(ζ·ω_n) ≈ 0.2 s for a car).
SETTLE_MARGIN = DEFAULT_POLICY.settle_margin


#: Samples per block of the reductions below: a figure over a 1 h record at 1 kHz makes
#: no full-length temporary (each would be 29 MB), only 0.5 MB ones.
BLOCK = 1 << 16


def _blocks(n: int, start: int = 0):
    return ((i, min(i + BLOCK, n)) for i in range(start, n, BLOCK))


def settled_at(settle: dict[str, float]) -> float:
    """:attr:`MethodResult.settle_time` of the settle times ``settle``."""
    vals = list(settle.values())
    return math.nan if any(math.isnan(v) for v in vals) else max(vals)


def window_start(t: np.ndarray, settle: dict[str, float], t_from: float | None = None,
                 final: bool = False) -> float:
    """:meth:`MethodResult.error_start` of a method with time base ``t`` and settle times
    ``settle``."""
    if t_from is not None:
        return float(t_from)
    start = float(t[0])
    if final:
        return start
    ts = settled_at(settle) + SETTLE_MARGIN
    return start if math.isnan(ts) else max(start, float(ts))


def _when(t: np.ndarray, last: int) -> float:
    """The time after the last sample ``last`` outside a band: ``t[0]`` when there is none
    (-1), nan when it is the record's last sample (never settled)."""
    if last < 0:
        return float(t[0])
    return float(t[last + 1]) if last + 1 < t.size else math.nan


def _peak(block: np.ndarray) -> float:
    """max |block| without an |x| copy (nan if a sample is nan)."""
    return max(float(np.max(block)), -float(np.min(block))) if block.size else 0.0


def peak_abs(x: np.ndarray) -> float:
    """max |x| by blocks (no |x| copy): nan if any sample is nan."""
    x = np.asarray(x)
    peaks = [_peak(x[i:i + BLOCK]) for i in range(0, x.size, BLOCK)]
    return float(np.max(peaks)) if peaks else math.nan


def settle_time(t: np.ndarray, history: Any, band: float = SETTLE_BAND) -> float:
    """First time [s] after which ``history`` stays within ±band·|final| of its final value.

    ``nan`` if the final value is not finite or the history never settles.
    """
    return settle_times(t, {"h": history}, None, None, band=band)["h"]


def roll_settle_time(t: np.ndarray, online: Any, final: Any,
                     error: float = SETTLE_ROLL_ERROR) -> float:
    """First time [s] after which the online roll angle stays within ``error`` · max|final|
    of the final model's roll angle ``final`` (``nan`` without a final roll angle)."""
    return settle_times(t, {}, online, final, error=error)["roll_angle"]


def settle_times(t: np.ndarray, histories: dict[str, Any], online: Any, final: Any, *,
                 band: float = SETTLE_BAND, error: float = SETTLE_ROLL_ERROR,
                 last: dict[str, float] | None = None, also: Sequence[Any] = (),
                 visit: Callable[[int, tuple[Any, ...], dict[str, float]], None] | None = None
                 ) -> dict[str, float]:
    """The settle times of one method, the one definition every output uses.

    Per parameter (``k1``, ``k2``, ``k``): the time after which its online history stays
    within ±``band`` of its final value; ``roll_angle``: the time after which the online
    roll angle stays within ``error`` of the peak of the final model's roll angle (nan
    when a final sample is not finite; an online roll angle not yet defined, nan before
    the first estimate, is not settled).  A method has settled
    (``MethodResult.settle_time``) at the latest of these.

    The series may be arrays or :class:`Lazy` series: they are read by blocks (two
    passes: the final values and the peak, then the bands), so that a 1 h record at
    1 kHz needs no full-length copy, and a streamed series is never held whole.
    ``last``: the histories' last samples when the caller has them (the final values of
    the run that streams them): the first pass then reads only ``final``.

    ``also``, ``visit``: further series streamed beside the second pass (when there is
    one), and ``visit(start, blocks of also, settle times as far as known)`` called per
    block: other figures of the same series are gathered in the same pass
    (:func:`rollid.scores.method_scores`'s, by ``identify._finish``).
    """
    t = np.asarray(t)
    n = t.size
    names = list(histories)
    src = [h if isinstance(h, Lazy) else np.asarray(h) for h in histories.values()]
    roll = final is not None and online is not None
    if roll:
        final = final if isinstance(final, Lazy) else np.asarray(final)
        online = online if isinstance(online, Lazy) else np.asarray(online)
    known = last is not None and all(name in last for name in names)
    ends = [float(last[name]) for name in names] if known and last is not None \
        else [math.nan] * len(src)
    peaks = []
    if roll or not known:
        first = [None] * len(src) if known else src
        for _, b in series_blocks([*first, final if roll else None], n):
            for j in range(len(src)):
                if not known and b[j].size:
                    ends[j] = float(b[j][-1])
            if roll:
                peaks.append(_peak(b[-1]))
    tols = [band * abs(f) if math.isfinite(f) and f != 0 else None for f in ends]
    peak = float(np.max(peaks)) if peaks else math.nan
    rtol = error * peak if roll and peak > 0 and math.isfinite(peak) else None
    hits = [-1] * (len(src) + 1)

    def settled() -> dict[str, float]:
        out = {name: _when(t, hits[j]) if tols[j] is not None else math.nan
               for j, name in enumerate(names)}
        out["roll_angle"] = _when(t, hits[-1]) if rtol is not None else math.nan
        return out

    if rtol is not None or any(x is not None for x in tols):
        stream = [s if tol is not None else None for s, tol in zip(src, tols, strict=True)]
        stream += [online, final] if rtol is not None else [None, None]
        m = len(stream)
        for i, b in series_blocks([*stream, *also], n):
            for j, tol in enumerate(tols):
                if tol is not None:
                    k = np.flatnonzero(~(np.abs(b[j] - ends[j]) <= tol))
                    if k.size:
                        hits[j] = i + int(k[-1])
            if rtol is not None:
                k = np.flatnonzero(~(np.abs(b[m - 2] - b[m - 1]) <= rtol))
                if k.size:
                    hits[-1] = i + int(k[-1])
            if visit is not None:
                visit(i, b[m:], settled())
    return settled()


# -- per-sample series that are not kept ---------------------------------------------------
# A result of a 1 h record at 1 kHz holds 3.6 M samples per series (29 MB each); a method
# has nine. What is a pure function of the record and the final model (the final model's
# roll angle, the fused roll angle, the online roll angle of a fixed-k observer) or a
# constant (the offline fit's "histories", a series of nan) is not stored: it is computed
# when asked for (the writers and the report ask once per output) and shared while anyone
# holds it.

def constant_series(value: float, n: int) -> np.ndarray:
    """``n`` samples of ``value`` as a read-only view of one float (0 bytes per sample)."""
    return np.broadcast_to(np.float64(value), (int(n),))


class Lazy:
    """A series computed by ``fn(*args)`` when asked for; ``fn`` may return a 2-D array
    whose rows are several series (:meth:`part` names one row).

    The result is not stored: a weak reference keeps it while any caller holds it (or
    holds one of its rows, a view of it), so reading series of one computation while
    one of them is held computes it once, and a series nobody holds costs no memory.
    ``fn`` must be a module-level function and ``args`` picklable (results pickle: the
    batch runner sends them between processes); an argument that is itself a
    :class:`Lazy` is computed first.
    """

    __slots__ = ("_ref", "_shared", "args", "fn", "index")

    def __init__(self, fn: Callable[..., Any], *args: Any, index: int | None = None) -> None:
        self.fn, self.args, self.index = fn, args, index
        self._ref: weakref.ref | None = None
        self._shared: dict[int, _Shared] = {}

    def part(self, index: int) -> Lazy:
        """Row ``index`` of the 2-D array ``fn`` returns."""
        return Lazy(_row, self, index, index=-1)

    def known(self, value: np.ndarray) -> np.ndarray:
        """Take ``value`` (which must be what ``fn(*args)`` returns, e.g. computed with
        other outputs of the same run) as the held result; returns it read-only."""
        value.flags.writeable = False
        self._ref = weakref.ref(value)
        return value

    def get(self) -> np.ndarray:
        """The whole value (the held one when there is one)."""
        held = self._ref() if self._ref is not None else None
        if held is not None:
            return held
        val = np.asarray(self.fn(*(a() if isinstance(a, Lazy) else a for a in self.args)))
        val.flags.writeable = False   # shared by every caller while held
        self._ref = weakref.ref(val)
        return val

    def __call__(self) -> np.ndarray:
        if self.index == -1:               # a row: the parent keeps the reference
            return _row(*self.args)
        return self.get()

    def held(self) -> np.ndarray | None:
        """The value if someone holds it now (nothing is computed)."""
        if self.index == -1:
            whole = self.args[0].held()
            return None if whole is None else whole[self.args[1]]
        return self._ref() if self._ref is not None else None

    def iter_blocks(self, chunk: int) -> Iterator[np.ndarray]:
        """The value by consecutive blocks of ``chunk`` samples (the last one shorter;
        2-D blocks of rows for a 2-D value), without computing the whole of it when
        ``fn`` has a streaming twin (``fn.blocks``, registered by :func:`streams`):
        the same numbers, each block computed from the state the previous one left."""
        if self.index == -1:
            parent, row = self.args
            for b in parent.iter_blocks(chunk):
                yield b[row]
            return
        whole = self.held()
        twin = getattr(self.fn, "blocks", None)
        if whole is None and twin is not None:
            yield from self._shared_blocks(twin, chunk)
            return
        if whole is None:
            whole = self.get()
        for i in range(0, whole.shape[-1], chunk):
            yield whole[..., i:i + chunk]

    def _shared_blocks(self, twin: Callable[..., Iterator[Any]], chunk: int
                       ) -> Iterator[Any]:
        """The twin's blocks, one running stream shared by every reader that starts
        while its first block is still buffered: a series read beside another series
        computed from it (an observer's k1 and the online roll angle simulated from that
        k1) is computed once, not once per reader.  A reader that falls more than
        :data:`SHARED_MAX` blocks behind the others continues on a stream of its own
        (the same numbers, computed again), so the buffer stays small."""
        sh = self._shared.get(chunk)
        if sh is None or sh.first > 0:
            sh = _Shared(twin(*self.args, chunk=chunk))
            self._shared[chunk] = sh
        me = object()
        sh.readers[me] = 0
        try:
            while True:
                i = sh.readers[me]
                j = i - sh.first
                if j >= len(sh.blocks):
                    if sh.done:
                        return
                    if len(sh.blocks) >= SHARED_MAX:
                        break                   # the others lag: go on alone
                    try:
                        b = next(sh.gen)
                    except StopIteration:
                        sh.done = True
                        return
                    _freeze(b)
                    sh.blocks.append(b)
                else:
                    b = sh.blocks[j]
                sh.readers[me] = i + 1
                # blocks every reader has passed go, but the newest stays (a reader that
                # starts now, reading beside this one, still finds the first block)
                low = min(sh.readers.values())
                while sh.first < low and len(sh.blocks) > 1:
                    sh.blocks.pop(0)
                    sh.first += 1
                yield b
        finally:
            del sh.readers[me]
            if not sh.readers and self._shared.get(chunk) is sh:
                del self._shared[chunk]
        own = twin(*self.args, chunk=chunk)
        for _ in range(i):
            next(own)
        yield from own

    def __getstate__(self) -> tuple[Any, ...]:
        return (self.fn, self.args, self.index)

    def __setstate__(self, state: tuple[Any, ...]) -> None:
        self.fn, self.args, self.index = state
        self._ref = None
        self._shared = {}


#: Blocks a shared stream (:meth:`Lazy._shared_blocks`) buffers for a lagging reader.
SHARED_MAX = 4


class _Shared:
    """One running stream of a streaming twin and the blocks not yet read by all."""

    __slots__ = ("blocks", "done", "first", "gen", "readers")

    def __init__(self, gen: Iterator[Any]) -> None:
        self.gen = gen
        self.blocks: list[Any] = []     # blocks first, first + 1, ...
        self.first = 0
        self.readers: dict[object, int] = {}   # reader -> index of its next block
        self.done = False


def _freeze(block: Any) -> None:
    """Blocks given to several readers are read-only."""
    for b in block if isinstance(block, tuple) else (block,):
        if isinstance(b, np.ndarray):
            b.flags.writeable = False


def streams(twin: Callable[..., Iterator[np.ndarray]]) -> Callable[[Callable], Callable]:
    """Decorator: ``fn`` (a :class:`Lazy` function) has the streaming twin ``twin``, which
    takes the same arguments (a :class:`Lazy` argument as it is, not computed) plus
    ``chunk=`` and yields ``fn``'s value by blocks of ``chunk`` samples."""
    def mark(fn: Callable) -> Callable:
        fn.blocks = twin    # type: ignore[attr-defined]
        return fn
    return mark


def series_blocks(series: Sequence[Any], n: int, chunk: int | None = None
                  ) -> Iterator[tuple[int, tuple[np.ndarray, ...]]]:
    """(start, blocks) of several series of ``n`` samples side by side, block by block:
    arrays are sliced, a :class:`Lazy` is streamed (:meth:`Lazy.iter_blocks`; rows of one
    computation are streamed once for all of them); ``None`` stays ``None``."""
    chunk = BLOCK if chunk is None else chunk
    gens: dict[int, Iterator[np.ndarray]] = {}
    plan: list[tuple[str, Any, Any]] = []
    for x in series:
        if isinstance(x, Lazy):
            if x.index == -1:
                parent, row = x.args
                if id(parent) not in gens:
                    gens[id(parent)] = parent.iter_blocks(chunk)
                plan.append(("row", id(parent), row))
            else:
                gens[id(x)] = x.iter_blocks(chunk)
                plan.append(("all", id(x), None))
        else:
            plan.append(("array", x, None))
    for i in range(0, n, chunk):
        got = {k: next(g) for k, g in gens.items()}
        out = []
        for kind, key, row in plan:
            if kind == "array":
                out.append(None if key is None else key[i:i + chunk])
            elif kind == "row":
                out.append(got[key][row])
            else:
                out.append(got[key])
        yield i, tuple(out)


def _row(parent: Lazy, index: int) -> np.ndarray:
    # a view: holding it keeps the whole computation (and so its other rows) alive
    return parent.get()[index]


def stack_rows(*series: np.ndarray) -> np.ndarray:
    """Series of equal length as the rows of one C-contiguous 2-D array (for
    :meth:`Lazy.part`)."""
    out = np.empty((len(series), np.asarray(series[0]).size))
    for i, x in enumerate(series):
        out[i] = x
    return out


class _Series:
    """A dataclass field that may hold a :class:`Lazy`: reading it gives the array."""

    def __init__(self, default: Any = dataclasses.MISSING) -> None:
        self.default = default

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            if self.default is dataclasses.MISSING:
                raise AttributeError(self.name)   # no default: a required field
            return self.default
        val = obj.__dict__[self.name]
        return val() if isinstance(val, Lazy) else val

    def __set__(self, obj: Any, value: Any) -> None:
        obj.__dict__[self.name] = value


@dataclass(frozen=True)
class ErrorFigures:
    """Roll-angle and roll-rate errors against a reference, after ``t_from`` [s].

    max_phi_deg : max |φ − φ̂| [deg]; max_phi_pct : that, in % of max |φ|;
    rms_phi_deg : RMS of φ − φ̂ [deg]; max_phidot_dps : max |φ̇ − φ̂̇| [deg/s].
    """

    t_from: float
    max_phi_deg: float
    max_phi_pct: float
    rms_phi_deg: float
    max_phidot_dps: float

    def as_dict(self) -> dict[str, float]:
        return {
            "t_from_s": self.t_from,
            "max_abs_e_phi_deg": self.max_phi_deg,
            "max_abs_e_phi_pct": self.max_phi_pct,
            "rms_e_phi_deg": self.rms_phi_deg,
            "max_abs_e_phidot_deg_s": self.max_phidot_dps,
        }


def start_index(t: np.ndarray, t_from: float) -> int:
    """The first sample of a window from ``t_from`` [s] on (``t.size`` for nan): ``t``
    increases, so the window is a suffix of the record."""
    return int(np.searchsorted(t, t_from, side="left")) if t_from == t_from else t.size


def error_part(i0: int, i: int, ref: np.ndarray, est: np.ndarray, dref: np.ndarray | None,
               dest: np.ndarray | None) -> tuple[int, float, float, float | None] | None:
    """One block's share of :class:`ErrorSums` (the block's samples ``i, i + 1, ...``; the
    window from sample ``i0``): samples, max |e|, Σe², max |ė| (``None`` without rates),
    or ``None`` for a block before the window."""
    a = max(0, i0 - i)
    if a >= ref.size:
        return None
    e = ref[a:] - est[a:]
    edmax = None
    if dref is not None and dest is not None:
        edmax = float(np.max(np.abs(dref[a:] - dest[a:])))
    return e.size, float(np.max(np.abs(e))), float(np.dot(e, e)), edmax


class ErrorSums:
    """The sums behind :class:`ErrorFigures`, gathered block by block (so that the figures
    of several series come from one pass over them: :func:`rollid.scores.method_scores`)."""

    def __init__(self, t: np.ndarray, t_from: float) -> None:
        self.t_from = t_from
        self.i0 = start_index(t, t_from)
        self.n = 0
        self.emax: list[float] = []
        self.edmax: list[float] = []
        self.ss = 0.0

    def add(self, i: int, ref: np.ndarray, est: np.ndarray, dref: np.ndarray | None,
            dest: np.ndarray | None) -> None:
        """Samples ``i, i + 1, ...`` of the reference and estimate (roll angle, rate)."""
        self.take(error_part(self.i0, i, ref, est, dref, dest))

    def take(self, part: tuple[int, float, float, float | None] | None) -> None:
        """Add one block's :func:`error_part` (blocks in the order of the record)."""
        if part is None:
            return
        n, emax, ss, edmax = part
        self.n += n
        self.emax.append(emax)
        self.ss += ss
        if edmax is not None:
            self.edmax.append(edmax)

    def figures(self, peak: float) -> ErrorFigures:
        """The figures, ``peak`` = max |reference| over the whole record."""
        if self.n == 0:
            nan = math.nan
            return ErrorFigures(self.t_from, nan, nan, nan, nan)
        max_e = float(np.max(self.emax))
        return ErrorFigures(
            t_from=float(self.t_from),
            max_phi_deg=math.degrees(max_e),
            max_phi_pct=100.0 * max_e / peak if peak > 0 else math.nan,
            rms_phi_deg=math.degrees(math.sqrt(self.ss / self.n)),
            max_phidot_dps=math.degrees(float(np.max(self.edmax))) if self.edmax
            else math.nan,
        )


def error_figures(
    t: np.ndarray,
    phi_ref: np.ndarray,
    phi_est: Any,
    phidot_ref: np.ndarray | None,
    phidot_est: Any,
    t_from: float = 0.0,
) -> ErrorFigures:
    """Error figures of an estimate against a reference from ``t_from`` on.

    The % figure is relative to max |φ| over the whole record, as in the paper.  The
    estimates may be :class:`Lazy` series (streamed by blocks, never held whole).
    """
    t = np.asarray(t)
    phi_ref = np.asarray(phi_ref)
    both = phidot_ref is not None and phidot_est is not None
    acc = ErrorSums(t, t_from)
    if acc.i0 < t.size:
        for i, (ref, est, dref, dest) in series_blocks(
                [phi_ref, _series(phi_est), phidot_ref if both else None,
                 _series(phidot_est) if both else None], t.size):
            acc.add(i, ref, est, dref, dest)
    return acc.figures(peak_abs(phi_ref))


def _series(x: Any) -> Any:
    return x if isinstance(x, Lazy) or x is None else np.asarray(x)


@dataclass(frozen=True, eq=False)
class MethodResult:
    """One identification method's answer on one record.

    Attributes
    ----------
    method : "rls" (Method 1), "smo" (Method 2, sliding-mode observer) or "oe" (Method 3,
        offline output-error fit: its histories are constant and its "online" series is
        the final model's).
    config : the configuration name ("default", "paper", ...).
    model : the final identified :class:`RollModel`, or ``None`` when invalid.
    valid : whether ``model`` may be used; ``reasons`` says why not (or notes).
    t : time [s] of the histories and series below (the record's time base).
    k1, k2, k : parameter histories [1/s², 1/s, rad/m], ``nan`` where undefined.
    settle : per parameter (``k1``, ``k2``, ``k``) the time [s] after which it stays
        within ±``Policy.settle_band`` (5 %) of its final value, and ``roll_angle``: the
        time after which the online roll angle stays within ``Policy.settle_roll_error``
        (5 %) of the peak of the final model's roll angle (``nan`` when it never does,
        or when there is no final model); see :func:`settle_times`.
    roll_angle, roll_rate : online, causal φ̂ [rad] and φ̂̇ [rad/s] computed
        with the parameters as they evolved.
    roll_angle_final, roll_rate_final : φ̂, φ̂̇ over the whole record from the
        model finally used: for "dynamic", re-simulated with the final model; for
        "gradient", K0·a_y fused with the integrated roll rate (φ̂̇ is then the
        measured roll rate); ``nan`` for "none".
    roll_angle_fused : the online φ̂ of the model used, fused causally with the
        measured roll rate (complementary filter: roll rate above, model below
        1/(2π·0.3 s) for a dynamic model; the gradient fusion for "gradient");
        ``nan`` for "none".
    identifiable : "dynamic", "gradient" or "none": what the record supports.
    model_used : "dynamic", "gradient" or "none": what gives the roll angle, after the
        honest model choice (a dynamic model must beat the static one on held-out data).
    gradient : roll gradient k/k1 [rad per m/s², body frame] of the model used (from
        the dynamic model, or the static fit); ``nan`` for "none".
    diagnostics : figures behind the verdicts (conditioning, coherence, ...).
    uncertainty : 95 % intervals of the figures of ``model`` (``"k1_ci95": [lo, hi]``, ...,
        see :mod:`rollid.uncertainty`), with ``"sd"`` and ``"basis"``; empty when none.
    """

    method: str
    config: str
    model: RollModel | None
    valid: bool
    reasons: tuple[str, ...]
    t: np.ndarray
    # each series may be given as a Lazy (computed when read, not kept; see Lazy)
    k1: np.ndarray = _Series()
    k2: np.ndarray = _Series()
    k: np.ndarray = _Series()
    settle: dict[str, float]
    roll_angle: np.ndarray = _Series()
    roll_rate: np.ndarray = _Series()
    roll_angle_final: np.ndarray = _Series()
    roll_rate_final: np.ndarray = _Series()
    roll_angle_fused: np.ndarray | None = _Series(None)
    identifiable: str = "dynamic"
    model_used: str = "dynamic"
    gradient: float = math.nan
    diagnostics: dict[str, Any] = field(default_factory=dict)
    uncertainty: dict[str, Any] = field(default_factory=dict)
    #: :func:`rollid.scores.method_scores`'s sums, gathered block by block in the pass
    #: that found the settle times (``identify._finish``): used only while they are for
    #: this result's very series and window (checked), else the figures take a pass of
    #: their own.
    score_parts: Any = field(default=None, repr=False, compare=False)

    def replace(self, **changes: Any) -> MethodResult:
        """A copy with some fields changed; series given lazily stay lazy
        (``dataclasses.replace`` would compute them all)."""
        kept = {f.name: self.__dict__[f.name] for f in dataclasses.fields(self)}
        return type(self)(**{**kept, **changes})

    def source(self, name: str) -> Any:
        """The series ``name`` as stored: an array, or the :class:`Lazy` that computes it
        (for figures that stream it by blocks instead of computing it whole)."""
        return self.__dict__[name]

    @property
    def gradient_deg_per_g(self) -> float:
        """Roll gradient of the model used [deg/g]."""
        return math.degrees(self.gradient) * G

    @property
    def settle_time(self) -> float:
        """Time [s] by which the method has settled: its parameters within their band
        and its online roll angle within its error (max over :attr:`settle`)."""
        return settled_at(self.settle)

    def error_start(self, t_from: float | None = None, final: bool = False) -> float:
        """The one definition of where error figures begin [s, record time].

        ``t_from`` when given (the same for every method and series); else, for the
        online (and online, fused) estimates, the settle time plus ``SETTLE_MARGIN``
        (the whole record when a method never settles); for the final model's roll
        angle, which uses no pre-settle parameter, the whole record.
        """
        return window_start(self.t, self.settle, t_from, final)

    def errors(
        self, roll_angle_ref: np.ndarray, roll_rate_ref: np.ndarray | None = None,
        t_from: float | None = None, final: bool = False, fused: bool = False,
    ) -> ErrorFigures:
        """Error figures against a reference roll angle [rad] (and roll rate [rad/s]).

        ``t_from`` defaults to :meth:`error_start`; ``final`` selects the
        series re-simulated with the final model instead of the online one,
        ``fused`` the online one fused with the roll rate.
        """
        if t_from is None:
            t_from = self.error_start(final=final)
        if fused and self.source("roll_angle_fused") is not None:
            # the fusion gives no roll-rate estimate of its own: φ̂̇ is the measured one
            return error_figures(self.t, roll_angle_ref, self.source("roll_angle_fused"),
                                 None, None, t_from)
        phi = self.source("roll_angle_final" if final else "roll_angle")
        phid = self.source("roll_rate_final" if final else "roll_rate")
        return error_figures(self.t, roll_angle_ref, phi, roll_rate_ref, phid, t_from)


@dataclass(frozen=True, eq=False)
class Identification:
    """All methods' answers on one record.

    record : the record as the methods saw it (offsets removed, skew compensated;
        the reference roll angle offset-corrected alike); ``original`` is the one
        given, untouched. ``notes`` say what was done to it and what that leaves.
    identifiability : the per-record verdict (``Identifiability.as_dict()`` form).
    """

    record: Record
    methods: dict[str, MethodResult]
    original: Record | None = None
    notes: tuple[str, ...] = ()
    identifiability: dict[str, Any] = field(default_factory=dict)
    #: roll to the horizontal and road bank (:class:`rollid.road.RoadEstimate`), when the
    #: record had speed and yaw rate
    road: Any = None

    def __getitem__(self, method: str) -> MethodResult:
        return self.methods[method]

    def __iter__(self):
        return iter(self.methods.values())

    def errors(self, t_from: float | None = None, final: bool = False) -> dict[str, ErrorFigures]:
        """Error figures per method against the record's reference roll angle.

        Raises ``ValueError`` when the record has no reference roll angle.
        """
        rec = self.record
        if rec.roll_angle is None:
            raise ValueError(f"{rec.source}: no reference roll angle to compare with")
        return {name: r.errors(rec.roll_angle, rec.roll_rate, t_from, final)
                for name, r in self.methods.items()}
