"""Parameter sets (cited, immutable, the one source of defaults) and the variable registry."""

from __future__ import annotations

import dataclasses

import pytest
from click.testing import CliRunner

from kneetribo.cli.main import cli
from kneetribo.parameters import MARIAN2023, NUMERICS, ParameterSet
from kneetribo.solvers.ehl.contact import TimeSettings
from kneetribo.solvers.ehl.results import ContactSummary
from kneetribo.stages.tribo import TriboContactStage
from kneetribo.study.config_models import SolverConfig
from kneetribo.variables import VARIABLES, attrs, axis_label, variable


def test_parameter_sets_are_immutable_cited_mappings():
    assert MARIAN2023["viscosity_Pa_s"] == 0.1 and MARIAN2023["tibia_radius_m"] == -0.058
    assert "Rothammer" in MARIAN2023.citation
    assert "laser scanning" in MARIAN2023.reference("roughness_rms_m")
    assert MARIAN2023.reference("femur_poisson_ratio") == MARIAN2023.citation
    with pytest.raises(AttributeError, match="immutable"):
        MARIAN2023.citation = "x"
    with pytest.raises(TypeError):
        MARIAN2023["viscosity_Pa_s"] = 1.0  # type: ignore[index]
    with pytest.raises(KeyError, match="did you mean viscosity_Pa_s"):
        MARIAN2023.parameter("viscosity_Pa")
    changed = MARIAN2023.updated(viscosity_Pa_s=0.2)
    assert isinstance(changed, ParameterSet) and changed["viscosity_Pa_s"] == 0.2
    assert MARIAN2023["viscosity_Pa_s"] == 0.1
    assert changed.reference("viscosity_Pa_s") == "changed by the user"


def test_one_default_per_parameter_in_stage_solver_study_and_cli():
    stage = TriboContactStage()
    assert stage == TriboContactStage.from_parameters()
    assert stage.viscosity_Pa_s == MARIAN2023["viscosity_Pa_s"]
    assert stage.asperity_set_name == MARIAN2023["asperity_set"]
    assert TimeSettings().min_steps == stage.time.min_steps == NUMERICS["min_steps"] == 250
    assert SolverConfig().min_steps == 250 and SolverConfig().nodes == NUMERICS["nodes"]
    help_text = " ".join(CliRunner().invoke(cli, ["ehl", "transient", "--help"]).output.split())
    assert "the largest time step is the cycle duration / min_steps [-] [default: 250" in help_text
    assert "sagittal tibial radius R_t, negative = concave" in help_text
    assert SolverConfig.model_fields["min_steps"].description == NUMERICS.help("min_steps")


def test_every_summary_field_is_registered_and_old_names_still_read():
    for f in dataclasses.fields(ContactSummary):
        assert f.name in VARIABLES, f.name
    assert attrs("min_film_thickness_m")["units"] == "m"
    assert axis_label("max_total_pressure_Pa") == "max total pressure [MPa]"
    assert axis_label("film_parameter_min") == "film parameter λ = h_min/σ [-]"
    assert variable("entrainment_velocity_m_per_s").display_scale == 1e3
    with pytest.raises(KeyError, match="min_film_thickness_m"):
        variable("min_film_thickness")
    values = {f.name: float(i) for i, f in enumerate(dataclasses.fields(ContactSummary))}
    summary = ContactSummary(**values)
    with pytest.raises(AttributeError):  # the pre-registry names are gone, not aliased
        summary.lambda_min  # noqa: B018
