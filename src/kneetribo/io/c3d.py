"""Marker trajectories from ``.c3d`` motion files, through the maintained ezc3d reader.

ezc3d (Michaud & Begon 2021, *J. Open Source Softw.* 6, 2911) is an optional dependency:
``pip install "kneetribo[c3d]"``. The result is the same
:class:`~kneetribo.io.trc.MarkerTrajectories` as :func:`kneetribo.io.trc.read_trc` returns,
with the same conventions: positions in metres, gaps as NaN (C3D marks an invalid sample by
a negative residual; all-zero samples are gaps too, as in DM's TRC files), markers empty for
the whole trial dropped with a warning that names them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetribo.errors import InputError
from kneetribo.io.trc import LENGTH_UNITS_M, MarkerTrajectories, drop_empty_markers


def read_c3d(path: str | Path) -> MarkerTrajectories:
    """Read the 3-D points of a C3D file as marker trajectories.

    Raises
    ------
    InputError
        If ezc3d is not installed, the file cannot be read, or its point unit is unknown.
    """
    path = Path(path)
    try:
        import ezc3d
    except ImportError:
        raise InputError(
            f"{path}: reading .c3d needs the optional extra: pip install 'kneetribo[c3d]'"
        ) from None
    if not path.is_file():
        raise InputError(f"{path}: C3D file does not exist")
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises plain RuntimeError/IOError with its own text
        raise InputError(f"{path}: cannot read the C3D file ({exc})") from None
    point = c3d["parameters"]["POINT"]
    labels = [str(label).strip() for label in point["LABELS"]["value"]]
    unit = str(point["UNITS"]["value"][0]).strip().lower() if "UNITS" in point else "mm"
    if unit not in LENGTH_UNITS_M:
        raise InputError(f"{path}: POINT:UNITS is {unit!r}; expected one of mm, cm, m")
    rate = float(c3d["header"]["points"]["frame_rate"])
    if not rate > 0:
        raise InputError(f"{path}: the point frame rate is {rate}; expected > 0 Hz")
    points = np.asarray(c3d["data"]["points"], dtype=float)[:3]  # (3, n_markers, n_frames)
    positions = np.transpose(points, (2, 1, 0)) * LENGTH_UNITS_M[unit]
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)[0].T
    gaps = (residuals < 0) | np.all(positions == 0.0, axis=2) | np.any(~np.isfinite(positions), 2)
    positions[gaps] = np.nan
    n_frames = positions.shape[0]
    first = int(c3d["header"]["points"]["first_frame"])
    time = (first + np.arange(n_frames)) / rate
    positions, names, dropped = drop_empty_markers(path, positions, labels)
    return MarkerTrajectories(
        path=path,
        time_s=time,
        positions_m=positions,
        marker_names=tuple(names),
        rate_hz=rate,
        source_units=unit,
        dropped_markers=dropped,
        metadata={"first_frame": first},
    )
