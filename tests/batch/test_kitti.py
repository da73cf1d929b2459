"""The shared KITTI drives (76 files, OXTS INS at 10 Hz) through the cluster."""

from __future__ import annotations

import pytest

from rollid import batch


def test_kitti_drives_on_the_cluster(shared_data, client, tmp_path):
    kitti = shared_data / "real" / "kitti_oxts"      # read in place, never copied
    if not kitti.is_dir():
        pytest.skip(f"measured drives not found at {kitti} (the KITTI OXTS drives)")
    files = batch.expand_paths([kitti])
    assert len(files) == 76        # SOURCE.md is not a measurement file
    # channel names from SOURCE.md: ay (body frame, with gravity), wx roll rate, INS roll
    opts = {"ay": "ay", "roll_rate": "wx", "roll_angle": "roll", "speed": "vf",
            "yaw_rate": "wz", "reference_frame": "horizontal", "methods": ("rls",)}
    table, summary = batch.run_batch(files, opts, client=client, out=tmp_path / "k.parquet")
    assert summary.files == 76 and summary.ok + summary.failed == 76
    assert set(table["file"]) == {str(f) for f in files}
    err = table[table["status"] == "error"]
    # what fails is the data (short drives, no lateral excitation), never rollid itself
    assert set(err["error_type"]) <= {"InputError"}, err["error"].tolist()[:3]
    ok = table[table["status"] == "ok"]
    assert summary.ok >= 20 and len(ok) >= summary.ok
    assert set(ok["verdict"]) <= {"dynamic", "gradient", "none"}
    assert ok["reference_roll_angle"].all() and ok["fs_Hz"].between(9.9, 10.1).all()
    dyn = ok[ok["model_used"] == "dynamic"]
    assert dyn["f_n_Hz"].notna().all() and dyn["k1"].gt(0).all()
    assert ok[ok["model_used"] == "none"]["roll_gradient_used_deg_per_g"].isna().all()
    assert table["file_date"].dt.year.eq(2011).all()
    # speed and yaw rate give the road bank (rollid.road): a few degrees at most
    assert ok["bank_mean_deg"].notna().all() and ok["bank_mean_deg"].abs().lt(10).all()
