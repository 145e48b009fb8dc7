"""Knee kinematics tables: conventions, units and errors naming file, line and column."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.io.kinematics import detect_convention, read_knee_kinematics, read_storage

DM_COLUMNS = ["knee_ant_r", "knee_sup_r", "knee_lat_r", "knee_flex_r", "knee_add_r", "knee_rot_r"]


def write_sto(path, columns, rows, header=("version=1",)):
    lines = [*header, "endheader", "\t".join(["time", *columns])]
    lines += ["\t".join(str(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def dm_rows(n=11):
    pct = np.linspace(0, 100, n)
    flex = -0.5 * np.sin(np.pi * pct / 100)  # knee_rot_r: negative in flexion
    return [[p, -0.007, 0.042, -0.001, 0.0, 0.05, f] for p, f in zip(pct, flex, strict=True)]


def test_dm_fluoroscopy_file_is_recognised_and_mapped(tmp_path):
    path = write_sto(tmp_path / "fluoro.sto", DM_COLUMNS, dm_rows())
    k = read_knee_kinematics(path, cycle_duration_s=1.2)
    assert k.convention == "dm-fluoroscopy" and k.side == "right"
    np.testing.assert_allclose(k.time_s[[0, -1]], [0.0, 1.2])
    assert k.periodic and k.implant_frames and k.femur_in_tibia
    assert k.rotation_axes == "xyz"
    # the angle columns are the x, y, z rotations (knee_rot_r is the flexion one)
    np.testing.assert_allclose(k.angles_rad[2], [r[6] for r in dm_rows()])
    np.testing.assert_allclose(k.translation_m[1], 0.042)


def test_dm_file_needs_the_cycle_duration(tmp_path):
    path = write_sto(tmp_path / "fluoro.sto", DM_COLUMNS, dm_rows())
    with pytest.raises(InputError, match=r"fluoro\.sto: time is in % of the gait cycle"):
        read_knee_kinematics(path)


def test_percent_time_outside_0_100_is_rejected(tmp_path):
    rows = [[t, 0, 0, 0, 0, 0, 0] for t in (0.0, 0.5, 1.0, 1.5, 2.0, 120.0)]
    path = write_sto(tmp_path / "s.sto", DM_COLUMNS, rows)
    with pytest.raises(InputError, match="% of the cycle"):
        read_knee_kinematics(path, cycle_duration_s=1.0)


def test_degrees_are_converted_for_flexion_only_models(tmp_path):
    rows = [[0.01 * i, 10.0 * i] for i in range(6)]
    path = write_sto(tmp_path / "ik.mot", ["knee_angle_l"], rows, header=("inDegrees=yes",))
    k = read_knee_kinematics(path)
    assert k.convention == "flexion-only" and k.side == "left" and not k.periodic
    np.testing.assert_allclose(k.angles_rad[2], np.radians([10.0 * i for i in range(6)]))
    gait2392 = read_knee_kinematics(path, flexion_sign=-1.0)
    np.testing.assert_allclose(gait2392.angles_rad[2], -k.angles_rad[2])


def test_radians_without_in_degrees_header(tmp_path):
    path = write_sto(tmp_path / "ik.sto", ["knee_angle_r"], [[0.01 * i, 0.1 * i] for i in range(6)])
    np.testing.assert_allclose(read_knee_kinematics(path).angles_rad[2][-1], 0.5)


def test_side_mismatch(tmp_path):
    path = write_sto(tmp_path / "ik.sto", ["knee_angle_r"], [[0.01 * i, 0.1] for i in range(6)])
    with pytest.raises(InputError, match="right knee, not the left"):
        read_knee_kinematics(path, side="left")


def test_missing_kinematic_columns_are_named(tmp_path):
    path = write_sto(tmp_path / "part.sto", DM_COLUMNS[:4], [[0, 1, 2, 3, 4], [1, 1, 2, 3, 4]])
    with pytest.raises(
        InputError,
        match=r"part\.sto: missing kinematic column\(s\) knee_add_r, "
        r"knee_rot_r",
    ):
        read_knee_kinematics(path, cycle_duration_s=1.0)
    other = write_sto(tmp_path / "hip.sto", ["hip_flexion_r"], [[0, 1], [1, 2]])
    with pytest.raises(InputError, match="hip.sto: missing kinematic columns"):
        read_knee_kinematics(other)


def test_time_not_increasing_names_the_line(tmp_path):
    rows = [[0.0, 0.1], [0.01, 0.2], [0.01, 0.3], [0.03, 0.4]]
    path = write_sto(tmp_path / "t.sto", ["knee_angle_r"], rows)
    # line 1 header, 2 endheader, 3 labels, 4.. data: the repeated time is on line 6
    with pytest.raises(InputError, match=r"t\.sto: time does not increase at line 6"):
        read_storage(path)


def test_nan_and_non_numbers_name_line_and_column(tmp_path):
    path = write_sto(tmp_path / "n.sto", ["knee_angle_r"], [[0.0, 0.1], [0.01, "nan"]])
    with pytest.raises(InputError, match=r"n\.sto: line 5, column 'knee_angle_r' is nan"):
        read_storage(path)
    path = write_sto(tmp_path / "x.sto", ["knee_angle_r"], [[0.0, 0.1], [0.01, "abc"]])
    with pytest.raises(InputError, match=r"line 5, column 'knee_angle_r': 'abc' is not a number"):
        read_storage(path)


def test_structural_errors(tmp_path):
    no_end = tmp_path / "noend.sto"
    no_end.write_text("version=1\ntime\tknee_angle_r\n0\t1\n")
    with pytest.raises(InputError, match="noend.sto: no 'endheader'"):
        read_storage(no_end)
    short = write_sto(tmp_path / "short.sto", ["knee_angle_r"], [[0.0, 0.1], [0.01]])
    with pytest.raises(InputError, match="short.sto: line 5 has 1 values, expected 2"):
        read_storage(short)
    no_time = write_sto(tmp_path / "notime.sto", ["knee_angle_r"], [[0.0, 0.1]])
    no_time.write_text(no_time.read_text().replace("time\t", "frame\t"))
    with pytest.raises(InputError, match="no 'time' column"):
        read_storage(no_time)
    with pytest.raises(InputError, match="absent.sto: cannot be read"):
        read_storage(tmp_path / "absent.sto")


def test_left_jam_coordinates_are_refused_clearly():
    cols = ["knee_flex_l", "knee_add_l", "knee_rot_l", "knee_tx_l", "knee_ty_l", "knee_tz_l"]
    with pytest.raises(InputError, match="left-knee OpenSim-JAM"):
        detect_convention(cols)
    assert detect_convention([c.replace("_l", "_r") for c in cols]) == ("opensim-jam", "right")
