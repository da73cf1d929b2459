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
