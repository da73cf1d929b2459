"""The per-vehicle fingerprint on tables with known values (no cluster needed)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rollid import batch
from rollid.record import InputError


def _row(file, value, *, used="dynamic", date=None, ci=None, status="ok", fn=1.5, zeta=0.3):
    r = {"file": file, "segment": 0, "method": "rls", "status": status, "model_used": used,
         "roll_gradient_used_deg_per_g": value, "f_n_Hz": fn if used == "dynamic" else np.nan,
         "damping_ratio": zeta if used == "dynamic" else np.nan,
         "file_date": pd.Timestamp(date, tz="UTC") if date else pd.NaT}
    if ci is not None:
        r["roll_gradient_used_deg_per_g_ci95_lo"] = value - ci
        r["roll_gradient_used_deg_per_g_ci95_hi"] = value + ci
    return r


def test_median_spread_outlier_and_drift():
    rng = np.random.default_rng(0)
    rows = [_row(f"/fleet/carA/d{i}.mf4", 4.0 + 0.05 * rng.standard_normal()) for i in range(8)]
    rows.append(_row("/fleet/carA/heavy.mf4", 5.5))                       # the outlier
    rows.append(_row("/fleet/carA/straight.mf4", np.nan, used="none"))    # nothing identified
    rows.append(_row("/fleet/carA/broken.mf4", np.nan, used=None, status="error"))
    days = np.arange(0, 300, 30)
    rows += [_row(f"/fleet/carB/d{i}.mf4", 3.0 + 0.1 * d / 30 + 0.01 * rng.standard_normal(),
                  used="gradient", date=pd.Timestamp("2024-01-01") + pd.Timedelta(days=int(d)))
             for i, d in enumerate(days)]
    fp = batch.fingerprint(batch.frame(rows), r"/(car\w)/").set_index("group")
    a, b = fp.loc["carA"], fp.loc["carB"]
    assert a["files"] == 10 and a["dynamic"] == 9 and a["gradient"] == 0
    assert a["roll_gradient_used_deg_per_g_n"] == 9
    assert a["roll_gradient_used_deg_per_g_median"] == pytest.approx(4.0, abs=0.05)
    assert 0.01 < a["roll_gradient_used_deg_per_g_spread"] < 0.15
    assert a["roll_gradient_used_deg_per_g_outliers"].startswith("heavy.mf4#0 (5.5)")
    assert ";" not in a["roll_gradient_used_deg_per_g_outliers"]
    assert a["f_n_Hz_median"] == 1.5 and np.isnan(a["roll_gradient_used_deg_per_g_drift_per_year"])
    # car B: judged 'gradient' only, so no f_n/ζ, and a drift of 0.1 deg/g per 30 days
    assert b["f_n_Hz_n"] == 0 and np.isnan(b["f_n_Hz_median"])
    drift = b["roll_gradient_used_deg_per_g_drift_per_year"]
    assert drift == pytest.approx(0.1 * 365.25 / 30, rel=0.03)
    assert b["roll_gradient_used_deg_per_g_drift_ci95_lo"] < drift
    assert b["roll_gradient_used_deg_per_g_drift_ci95_hi"] > drift
    assert b["date_first"] == pd.Timestamp("2024-01-01", tz="UTC")


def test_intervals_weight_the_median():
    rows = [_row("/v/x/a.csv", 3.0, ci=0.01), _row("/v/x/b.csv", 4.0, ci=1.0),
            _row("/v/x/c.csv", 4.1, ci=1.0)]
    fp = batch.fingerprint(batch.frame(rows), "/v/(x)/").iloc[0]
    assert fp["roll_gradient_used_deg_per_g_weighted"]
    assert fp["roll_gradient_used_deg_per_g_median"] == 3.0   # the precise drive dominates
    # without intervals on one drive, all weigh the same: the plain median
    rows[2] = _row("/v/x/c.csv", 4.1)
    fp = batch.fingerprint(batch.frame(rows), "/v/(x)/").iloc[0]
    assert not fp["roll_gradient_used_deg_per_g_weighted"]
    assert fp["roll_gradient_used_deg_per_g_median"] == 4.0


def test_group_by_column_named_group_and_bad_regex():
    t = batch.frame([{**_row("/a/car1_x.csv", 1.0), "vehicle": "V1"},
                     {**_row("/b/car2_y.csv", 2.0), "vehicle": "V2"}], ("vehicle",))
    assert list(batch.group_keys(t, "vehicle")) == ["V1", "V2"]
    assert list(batch.group_keys(t, r"(?P<vehicle>car\d)_")) == ["car1", "car2"]
    assert batch.group_keys(t, "nomatch").isna().all()
    with pytest.raises(InputError, match="regular expression"):
        batch.group_keys(t, "car(")


def test_file_date_from_names_and_tags():
    assert batch.file_date("/x/2011_09_26_drive_0001_oxts.csv.gz") == \
        pd.Timestamp("2011-09-26", tz="UTC")
    assert batch.file_date("/x/log-20240301-142530.mf4") == \
        pd.Timestamp("2024-03-01 14:25:30", tz="UTC")
    assert batch.file_date("/2023-05-02/run7.csv") == pd.Timestamp("2023-05-02", tz="UTC")
    assert batch.file_date("/x/drive_20119999.csv") is pd.NaT
    assert batch.file_date("/x/2011_09_26.csv", {"date": "2020-01-02"}) == \
        pd.Timestamp("2020-01-02", tz="UTC")
