"""Asperity calibration over a gait cycle, and named-set files used by a study."""

from __future__ import annotations

import json

import pytest

from kneetribo.chain import KneeTriboChain
from kneetribo.cycles import CompartmentInputs
from kneetribo.errors import InputError
from kneetribo.examples import gait_like_cycle
from kneetribo.physics.greenwood_tripp import AsperityParameters
from kneetribo.solvers.ehl.contact import SolverSettings, TimeSettings
from kneetribo.stages.implant import ImplantGeometry
from kneetribo.stages.tribo import TriboContactStage
from kneetribo.study.calibration import (
    CalibrationTarget,
    calibrate_asperities,
    read_asperity_sets,
    write_asperity_set,
)
from kneetribo.study.config import load_study

from .byo import write_cycles, write_study


def _coarse_chain():
    tribo = TriboContactStage(solver=SolverSettings(nodes=101), time=TimeSettings(min_steps=150))
    return KneeTriboChain(ImplantGeometry.paper_marian2023(), tribo=tribo)


def _inputs():
    cycle = gait_like_cycle(samples=101)
    return CompartmentInputs(cycle, cycle, 2 * cycle.load_N, source="test cycle")


def test_fitted_set_meets_the_target_and_lambda_rises_with_stiffness():
    target = CalibrationTarget(min_film_parameter=1.3)
    result = calibrate_asperities(_coarse_chain(), _inputs(), target=target, name="t13")
    assert result.min_film_parameter == pytest.approx(1.3, rel=2e-3)
    # the film parameter grows monotonically with the asperity stiffness nβσ
    values = sorted(set(result.evaluations))
    lam = [v[1] for v in values]
    assert all(b > a for a, b in zip(lam, lam[1:], strict=False))
    assert result.parameters.source.startswith("calibrated to min lambda_min = 1.3")
    assert "test cycle" in result.parameters.source
    # a stiffer target needs a stiffer surface than the library's λ≈1 calibration
    from kneetribo.parameters import asperity_set

    assert (
        result.parameters.density_radius_roughness
        > asperity_set("calibrated-marian2023").density_radius_roughness
    )


def test_unreachable_target_names_the_bracket():
    with pytest.raises(InputError, match="outside the bracket"):
        calibrate_asperities(
            _coarse_chain(), _inputs(), target=CalibrationTarget(9.0), bracket=(0.5, 2.0)
        )


def test_set_file_round_trip_and_use_in_a_study(tmp_path):
    params = AsperityParameters("mine", 2.5, 2e-3, "calibrated to something")
    path = write_asperity_set(tmp_path / "sets.json", params, min_film_parameter=1.0)
    write_asperity_set(path, AsperityParameters("other", 1.0, 1e-3, "x"))
    sets = read_asperity_sets(path)
    assert sets["mine"] == params and set(sets) == {"mine", "other"}
    assert json.loads(path.read_text())["sets"][0]["min_film_parameter"] == 1.0

    study_path = write_study(
        tmp_path,
        {"A": (70.0, write_cycles(tmp_path, [2000.0]))},
        extra='\n[roughness]\nasperity_set = "mine"\nasperity_set_file = "sets.json"\n',
    )
    chain = load_study(study_path).chain("right")
    assert chain.tribo.contact().asperity == params
    bad = study_path.read_text().replace('asperity_set = "mine"', 'asperity_set = "nope"')
    study_path.write_text(bad)
    with pytest.raises(InputError, match="'nope' is not in .*sets.json"):
        load_study(study_path).chain("right")
    (tmp_path / "sets.json").write_text("{}")
    with pytest.raises(InputError, match="not a kneetribo asperity-set file"):
        read_asperity_sets(tmp_path / "sets.json")
