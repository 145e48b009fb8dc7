"""Input checks of stage 1 on the subject's own model (no OpenSim needed)."""

import pytest

from kneetribo.errors import InputError
from kneetribo.msk.subject_pipeline import check_subject_model


def test_dm_osim_is_accepted(shared_data):
    check_subject_model(shared_data / "grand-challenge-dm" / "model" / "DM.osim")


def test_a_generic_model_is_refused_with_what_it_lacks(shared_data):
    model = shared_data / "opensim-models" / "Rajagopal" / "Rajagopal2016.osim"
    with pytest.raises(InputError, match=r"Rajagopal2016.osim: not a model with an implant "
                                         r"knee like DM.osim; it lacks coordinates .*knee_tx_r"):
        check_subject_model(model)


def test_a_file_that_is_not_a_model_names_the_file(tmp_path):
    bad = tmp_path / "bad.osim"
    bad.write_text("<OpenSimDocument><Nothing/></OpenSimDocument>")
    with pytest.raises(InputError, match="bad.osim"):
        check_subject_model(bad)
