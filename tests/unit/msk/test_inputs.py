"""The inputs of a stage-1 run and their flat keyword form."""

from __future__ import annotations

from pathlib import Path

import pytest

from kneetribo.errors import InputError
from kneetribo.msk.grf.settings import GrfSettings
from kneetribo.msk.inputs import MeasuredGrf, PredictedGrf, TrialInputs, inputs_from_options


def test_trial_inputs_check_the_mass_and_take_paths():
    trial = TrialInputs("a.trc", 70.0, static_trc="s.trc")
    assert trial.markers_trc == Path("a.trc") and trial.static_trc == Path("s.trc")
    assert trial.subject_model is None and trial.generic_model is None
    for mass in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="mass must be a positive"):
            TrialInputs("a.trc", mass)


def test_options_choose_the_ground_reactions():
    trial, ground = inputs_from_options(
        trial_trc="a.trc", mass_kg=70.0, external_loads_file="x.xml", grf_file="g.sto"
    )
    assert ground == MeasuredGrf(Path("x.xml"), Path("g.sto"))
    assert trial == TrialInputs(Path("a.trc"), 70.0)
    # Plates given win over a prediction asked for (as the command line documents).
    _, ground = inputs_from_options(
        trial_trc="a.trc", mass_kg=70.0, external_loads_file="x.xml", predict_grf=True
    )
    assert ground == MeasuredGrf(Path("x.xml"))
    settings = GrfSettings(friction_coefficient=0.8)
    _, ground = inputs_from_options(
        trial_trc="a.trc", mass_kg=70.0, predict_grf=True, grf_settings=settings
    )
    assert ground == PredictedGrf(settings)
    _, ground = inputs_from_options(trial_trc="a.trc", mass_kg=70.0, predict_grf=True)
    assert ground == PredictedGrf()


def test_options_errors():
    with pytest.raises(InputError, match="no ground reactions given"):
        inputs_from_options(trial_trc="a.trc", mass_kg=70.0)
    with pytest.raises(InputError, match="--grf needs --external-loads"):
        inputs_from_options(trial_trc="a.trc", mass_kg=70.0, grf_file="g.sto")
    with pytest.raises(InputError, match="mass"):
        inputs_from_options(trial_trc="a.trc", mass_kg=0.0, predict_grf=True)
    with pytest.raises(TypeError, match="grf_only"):
        inputs_from_options(trial_trc="a.trc", mass_kg=70.0, predict_grf=True, grf_only=True)
