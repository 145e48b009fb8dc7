"""Tests of the pipeline's helpers: marker mapping, moved markers, SO log parsing, splicing."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.io.trc import MarkerTrajectories
from kneetribo.msk import opensim_tools as ot
from kneetribo.msk.pipeline import RAJAGOPAL_ALIASES, _body_for_label, moved_markers


def test_knee_healthy_labels_go_to_the_right_bodies():
    # "Melb" is knee-healthy's medial *elbow*, "Mkn"/"Man" its medial knee and ankle.
    assert _body_for_label("R.Melb") == "humerus_r"
    assert _body_for_label("L.Mkn") == "femur_l"
    assert _body_for_label("R.Man") == "tibia_r"
    # "forearm" contains "arm": it must still land on the forearm, not the humerus.
    assert _body_for_label("R.Forearm") == "radius_r"
    assert _body_for_label("L.Bicep") == "humerus_l"
    assert _body_for_label("R.SH2") == "tibia_r" and _body_for_label("L.TH4") == "femur_l"
    assert "R.Melb" not in RAJAGOPAL_ALIASES["RMFC"]
    assert "R.Mkn" in RAJAGOPAL_ALIASES["RMFC"] and "R.Man" in RAJAGOPAL_ALIASES["RMMAL"]
    assert "R.Melb" in RAJAGOPAL_ALIASES["RMEL"]


def _rigid(points, n, shift=None):
    """A rigid cluster translating along x; ``shift`` moves one marker on the body."""
    time = np.arange(n) / 100.0
    positions = np.repeat(np.asarray(points, float)[None], n, axis=0)
    positions[:, :, 0] += time[:, None]
    if shift is not None:
        index, offset = shift
        positions[:, index] += offset
    return MarkerTrajectories(None, time, positions, ("A", "B", "C", "D"), 100.0)


def test_moved_markers_finds_the_marker_that_moved_on_its_body():
    points = [[0, 0, 0], [0.2, 0, 0], [0, 0.3, 0], [0.1, 0.1, 0.1]]
    static = _rigid(points, 50)
    walking = _rigid(points, 80, shift=(2, [0.0, 0.05, 0.0]))  # C is 5 cm higher
    body_of = dict.fromkeys("ABCD", "torso")
    moved = moved_markers(body_of, static, (0.0, 0.49), walking, list("ABCD"))
    assert list(moved) == ["C"] and moved["C"] == pytest.approx(0.05, abs=0.01)
    assert moved_markers(body_of, static, (0.0, 0.49), _rigid(points, 80), list("ABCD")) == {}
    # Fewer than three markers on a body: nothing to judge.
    two = {"A": "torso", "C": "torso", "B": "pelvis", "D": "femur_r"}
    assert moved_markers(two, static, (0.0, 0.49), walking, list("ABCD")) == {}


def test_failed_times_parse_the_sentence_final_period():
    text = (
        "[warning] StaticOptimization.record: The optimizer could not find a solution at "
        "time = 2.4999699999999523.\n"
        "[warning] ... could not find a solution at time = 3.1e+00.\n"
    )
    assert ot.failed_times_in_log(text) == [2.4999699999999523, 3.1]


def _table(path, rows):
    lines = ["ModelForces", "version=1", f"nRows={len(rows)}", "nColumns=3", "endheader"]
    lines.append("time\ta\tb")
    lines += ["\t".join(f"{v:.8f}" for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_splice_rows_replaces_only_the_retried_frames(tmp_path):
    target = _table(tmp_path / "t.sto", [[0.0, 1, 1], [0.01, 2, 2], [0.02, 3, 3]])
    source = _table(tmp_path / "s.sto", [[0.0, 9, 9], [0.01, 7, 8]])
    assert ot.splice_rows(target, source, [0.01, 0.5]) == [0.01]
    lines = target.read_text().splitlines()
    assert lines[:6][-1] == "time\ta\tb"
    assert [line.split()[1] for line in lines[6:]] == ["1.00000000", "7.00000000", "3.00000000"]


def _dm_trial(shared_data, name, grf="grf"):
    import warnings

    from kneetribo.io.external_loads import read_external_loads
    from kneetribo.io.sto import read_sto
    from kneetribo.io.trc import read_trc

    motion = shared_data / "grand-challenge-dm" / "motion"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        markers = read_trc(motion / f"DM_ngait_{name}_new.trc")
    return (
        markers,
        read_sto(motion / f"DM_ngait_{name}_{grf}.sto"),
        read_external_loads(motion / f"DM_ngait_{name}_external_loads.xml"),
    )


def test_dm_cycles_fully_and_partly_on_plates(shared_data):
    from kneetribo.msk.pipeline import MskSettings, detect_cycles

    markers, grf, loads = _dm_trial(shared_data, "og1")
    cycles, events = detect_cycles(markers, MskSettings(), grf, loads)
    assert len(cycles) == 1 and cycles[0][0] == pytest.approx(2.406, abs=0.005)
    assert events["contralateral_off_plates"] == []
    # og4: the left stance around the right heel strike (begun at 2.43 s) is off the plates;
    # the right knee does not depend on it, the cycle is used and flagged.
    markers, grf, loads = _dm_trial(shared_data, "og4")
    cycles, events = detect_cycles(markers, MskSettings(), grf, loads)
    assert len(cycles) == 1 and cycles[0][0] == pytest.approx(3.081, abs=0.005)
    assert events["contralateral_off_plates"] == [list(cycles[0])]


def test_dm_treadmill_cycles_from_the_belt_plates(shared_data):
    from kneetribo.msk.pipeline import MskSettings, detect_cycles

    markers, grf, loads = _dm_trial(shared_data, "tmf_slow1", grf="grf_filt")
    cycles, events = detect_cycles(markers, MskSettings(max_cycles=8), grf, loads)
    assert len(cycles) == 8 and events["contralateral_off_plates"] == []
    # Every cycle starts at a plate heel strike, 1.4–1.7 s long (slow walking).
    assert all(
        np.min(np.abs(np.array(events["plate_heel_strikes_s"]) - a)) < 1e-6 for a, _ in cycles
    )
    assert all(1.4 < b - a < 1.7 for a, b in cycles)


def test_with_stronger_reserves_changes_only_the_other_legs_reserves(tmp_path):
    model = tmp_path / "m.osim"
    model.write_text(
        "<OpenSimDocument><Model><ForceSet><objects>"
        '<CoordinateActuator name="reserve_knee_angle_l"><coordinate>knee_angle_l</coordinate>'
        "<optimal_force>1</optimal_force></CoordinateActuator>"
        '<CoordinateActuator name="reserve_knee_angle_r"><coordinate>knee_angle_r</coordinate>'
        "<optimal_force>1</optimal_force></CoordinateActuator>"
        '<CoordinateActuator name="elbow_flex_l"><coordinate>elbow_flex_l</coordinate>'
        "<optimal_force>10</optimal_force></CoordinateActuator>"
        "</objects></ForceSet></Model></OpenSimDocument>"
    )
    out = tmp_path / "strong.osim"
    assert ot.with_stronger_reserves(model, out, "l", 100.0) == 1
    text = out.read_text()
    assert text.count("<optimal_force>100</optimal_force>") == 1
    assert text.count("<optimal_force>1</optimal_force>") == 1  # the right knee's reserve
    assert "<optimal_force>10</optimal_force>" in text  # Rajagopal's own arm actuator
