"""The C3D reader on files written by ezc3d itself (known values, gaps, units)."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.io.c3d import read_c3d

ezc3d = pytest.importorskip("ezc3d")


def _write(path, points_mm, labels, rate=100.0, invalid=()):
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    n_frames = points_mm.shape[0]
    data = np.ones((4, len(labels), n_frames))
    data[:3] = np.transpose(points_mm, (2, 1, 0))
    c3d["data"]["points"] = data
    residuals = np.zeros((1, len(labels), n_frames))
    for frame, marker in invalid:
        residuals[0, marker, frame] = -1.0
    c3d["data"]["meta_points"]["residuals"] = residuals
    c3d.write(str(path))


def test_positions_in_metres_times_and_gaps(tmp_path):
    frames = 5
    pts = np.zeros((frames, 3, 3))
    pts[:, 0] = [[100.0 + f, 200.0, 300.0] for f in range(frames)]
    pts[:, 1] = [[10.0, 20.0, 30.0]] * frames
    path = tmp_path / "trial.c3d"
    # marker 2 is all zeros (empty); marker 1 frame 2 flagged invalid by its residual
    _write(path, pts, ["HEEL", "TOE", "EMPTY"], rate=100.0, invalid=[(2, 1)])
    with pytest.warns(UserWarning, match="EMPTY"):
        markers = read_c3d(path)
    assert markers.marker_names == ("HEEL", "TOE")
    assert markers.dropped_markers == ("EMPTY",)
    assert markers.rate_hz == pytest.approx(100.0)
    np.testing.assert_allclose(np.diff(markers.time_s), 0.01, rtol=1e-6)
    np.testing.assert_allclose(markers.marker("HEEL")[3], [0.103, 0.2, 0.3], rtol=1e-6)
    assert np.isnan(markers.marker("TOE")[2]).all()
    assert np.isfinite(markers.marker("TOE")[[0, 1, 3, 4]]).all()


def test_unreadable_and_missing_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_c3d(tmp_path / "none.c3d")
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"not a c3d file at all")
    with pytest.raises(InputError, match="cannot read the C3D file"):
        read_c3d(bad)
