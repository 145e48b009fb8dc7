"""Tests of the .sto/.mot table reader and writer."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.io.sto import read_sto, write_sto


def test_old_style_header_with_name_and_in_degrees(tmp_path):
    path = tmp_path / "walk.mot"
    path.write_text(
        "walk.mot\nversion=1\nnRows 2\nnColumns 3\ninDegrees=yes\nendheader\n"
        "time\tknee_angle_r\tpelvis_tx\n0.0\t10\t0.5\n0.01\t20\t0.6\n"
    )
    table = read_sto(path)
    assert table.name == "walk.mot" and table.in_degrees is True
    assert table.labels == ("knee_angle_r", "pelvis_tx")
    np.testing.assert_allclose(table.column("knee_angle_r"), [10, 20])
    assert (table.t0_s, table.t1_s) == (0.0, 0.01)


def test_round_trip(tmp_path):
    time = np.linspace(0, 1, 5)
    data = np.column_stack([np.sin(time), np.cos(time)])
    path = write_sto(tmp_path / "t.sto", time, data, ["a", "b"], in_degrees=False)
    table = read_sto(path)
    assert table.in_degrees is False
    np.testing.assert_allclose(table.data, data, rtol=1e-9)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("version=1\ntime\ta\n0\t1\n", "endheader"),
        ("endheader\nx\ta\n0\t1\n", "first column label to be 'time'"),
        ("endheader\ntime\ta\n0\t1\n0.1\n", r":4: expected 2 values"),
        ("nRows=3\nendheader\ntime\ta\n0\t1\n", "nRows=3 but 1"),
        ("endheader\ntime\ta\n0\t1\n0\t2\n", "time must increase"),
        ("endheader\ntime\ta\n0\tx\n", r":3: expected numbers"),
    ],
)
def test_malformed_tables_name_what_is_wrong(tmp_path, text, match):
    path = tmp_path / "bad.sto"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        read_sto(path)


def test_missing_column_lists_similar_labels(tmp_path):
    path = write_sto(
        tmp_path / "t.sto",
        np.array([0.0]),
        np.array([[1.0, 2.0]]),
        ["ground_force_vx", "ground_force_vy"],
    )
    with pytest.raises(InputError, match="similar: ground_force_vx"):
        read_sto(path).column("ground_force_1_vx")


def test_real_dm_grf(shared_data):
    table = read_sto(shared_data / "grand-challenge-dm" / "motion" / "DM_ngait_og1_grf.sto")
    assert table.data.shape == (3809, 27)
    assert table.in_degrees is None  # the header has no inDegrees flag
    # 1200 Hz force plates; the peak vertical force is about one body weight (70 kg).
    np.testing.assert_allclose(np.median(np.diff(table.time_s)), 1 / 1200, rtol=1e-3)
    assert 650 < table.column("ground_force_1_vy").max() < 900


def test_real_knee_healthy_grf_old_header(shared_data):
    table = read_sto(shared_data / "knee-healthy" / "overground_17_grf.mot")
    assert table.name == "overground_17_grf.mot" and table.in_degrees is False
    assert table.data.shape == (5150, 27)
