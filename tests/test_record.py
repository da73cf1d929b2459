import numpy as np
import pytest

from rollid import InputError, Record


def _arrays(n=200):
    t = np.arange(n) * 0.01
    return t, np.sin(t), np.cos(t)


def test_valid_record_is_copied_and_read_only():
    t, ay, p = _arrays()
    rec = Record(t=t, ay=ay, roll_rate=p)
    assert rec.fs == pytest.approx(100.0)
    ay[0] = 99.0
    assert rec.ay[0] == 0.0  # the caller's array is not shared
    with pytest.raises(ValueError):
        rec.ay[1] = 1.0


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda t, a, p: (t, np.where(np.arange(a.size) == 5, np.nan, a), p), "NaN at sample 5"),
        (lambda t, a, p: (t, a, np.where(np.arange(p.size) == 7, np.inf, p)), "infinite"),
        (lambda t, a, p: (np.concatenate([t[:10], t[9:-1]]), a, p), "not strictly increasing"),
        (lambda t, a, p: (t[:20], a[:20], p[:20]), "too short"),
        (lambda t, a, p: (t, a[:-1], p), "mismatched lengths"),
    ],
)
def test_bad_input_named(mutate, message):
    t, ay, p = mutate(*_arrays())
    with pytest.raises(InputError, match=message) as err:
        Record(t=t, ay=ay, roll_rate=p, source="drive.csv")
    assert "drive.csv" in str(err.value)
    assert isinstance(err.value, ValueError)


def test_non_uniform_time_refused():
    t, ay, p = _arrays()
    t = t.copy()
    t[50:] += 0.004
    with pytest.raises(InputError, match="not uniform"):
        Record(t=t, ay=ay, roll_rate=p)


def _validated_slice(rec, a, b):
    # what Record.slice did before trusting a validated record's stretch: a new Record
    return rec.replace(**{r: (None if getattr(rec, r) is None else getattr(rec, r)[a:b])
                          for r in ("t", "ay", "roll_rate", "roll_angle", "speed", "steer",
                                    "yaw_rate", "ax")})


@pytest.mark.parametrize("jitter", [0.0, 4e-4, 6e-4])
def test_trusted_slice_equals_a_validated_one(jitter):
    rng = np.random.default_rng(3)
    n = 500
    # jitter 4e-4: steps spread by up to 8e-4 of dt, which settles uniformity for every
    # stretch; 6e-4: up to 1.2e-3, which does not: the median does (a stretch's own
    # steps are looked at, and the validated path taken where they do not settle it)
    t = np.cumsum(0.01 * (1.0 + jitter * rng.uniform(-1, 1, n)))
    rec = Record(t=t, ay=np.sin(t), roll_rate=np.cos(t), speed=np.full(n, 20.0),
                 ay_frame="road", source="drive.csv", channels={"ay": "Car.ay"},
                 units={"ay": "g"}, meta={"car": "x"})
    for a, b in [(0, 300), (120, 500), (7, 58)]:
        got, want = rec.slice(a, b), _validated_slice(rec, a, b)
        for f in ("t", "ay", "roll_rate", "roll_angle", "speed", "steer", "yaw_rate", "ax"):
            x, y = getattr(got, f), getattr(want, f)
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_array_equal(x, y)
                assert not x.flags.writeable
        for f in ("ay_frame", "source", "channels", "units", "meta"):
            assert getattr(got, f) == getattr(want, f)
        assert got.meta is not rec.meta and got.channels is not rec.channels
        assert got.dt == want.dt and got.n == b - a
        # a stretch of a stretch, and a replace of it, still pass the gate
        assert got.slice(0, got.n - 1).n == got.n - 1
        assert got.replace(ay=got.ay * 2).n == got.n


def test_slice_too_short_or_non_uniform_still_refused():
    t, ay, p = _arrays(400)
    rec = Record(t=t, ay=ay, roll_rate=p)
    with pytest.raises(InputError, match="too short"):
        rec.slice(10, 40)
    # a record within the tolerance whose stretch alone is not: the stretch is checked
    # as a record of its own (its median step differs from the whole record's)
    steps = np.full(399, 0.01)
    steps[250:] *= 1.0009
    steps[300] = 0.01 * 0.9998
    t = np.r_[0.0, np.cumsum(steps)]
    rec = Record(t=t, ay=ay, roll_rate=p)          # median 0.01: varies by 0.09 %
    assert rec.slice(0, 300).n == 300
    with pytest.raises(InputError, match="not uniform"):
        rec.slice(260, 400)                         # median 0.010009: by 0.11 %


def test_a_checked_signal_and_its_views_are_not_checked_again():
    from rollid.record import check_signal, checked_signal

    t, ay, p = _arrays(300)
    rec = Record(t=t, ay=ay, roll_rate=p)
    chunk = rec.ay[10:200]
    assert checked_signal(rec.ay) and checked_signal(chunk)
    assert check_signal(chunk, "ay") is chunk
    with pytest.raises(InputError, match="mismatched"):
        check_signal(chunk, "ay", n=5)
    # what anybody can still change is checked (and copied) as before
    mine = np.array(ay)
    assert not checked_signal(mine)
    view = mine[:]
    view.setflags(write=False)
    assert not checked_signal(view)         # read-only, but its base is not
    mine[3] = np.nan
    with pytest.raises(InputError, match="NaN at sample 3"):
        check_signal(view, "ay")
    assert not checked_signal(rec.ay.astype(np.float32))
