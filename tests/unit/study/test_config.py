"""Study files: validation errors name the key; the built-in example is valid."""

from __future__ import annotations

import pytest

from kneetribo.errors import InputError
from kneetribo.study.config import example_study_path, load_study, parse_study

from .byo import IMPLANT, write_study


def _implant():
    import tomllib

    return tomllib.loads(IMPLANT)["implant"]


def _study(**overrides):
    data = {
        "name": "s",
        "implant": _implant(),
        "subjects": [{"name": "A", "mass_kg": 70.0, "trials": [{"compartment_loads": ["a.csv"]}]}],
    }
    data.update(overrides)
    return data


def test_builtin_example_study_is_valid():
    study = load_study(example_study_path())
    names = [s.name for s in study.config.subjects]
    assert names == ["DM", "subject01", "knee-healthy"]
    dm = study.config.subjects[0]
    assert dm.max_cycles == 3 and dm.side == "right" and dm.mass_kg == 70.0
    assert study.config.msk.recruitment == "volume-weighted-2"
    # every subject's stage 1 on DM.osim; the healthy subjects' scaled to their static trials
    trials = [s.trials[0] for s in study.config.subjects]
    assert all(t.model.endswith("grand-challenge-dm/model/DM.osim") for t in trials)
    assert [t.static is not None for t in trials] == [False, True, True]


def test_defaults_are_the_papers_parameters():
    from kneetribo.parameters import MARIAN2023

    config = parse_study(_study())
    assert config.lubricant.viscosity_Pa_s == MARIAN2023["viscosity_Pa_s"]
    assert config.roughness.rms_m == MARIAN2023["roughness_rms_m"]
    assert config.materials.tibia_youngs_modulus_Pa == MARIAN2023["tibia_youngs_modulus_Pa"]


def test_unknown_key_is_named_with_the_closest_known_one():
    with pytest.raises(InputError) as err:
        parse_study(_study(lubricant={"viscosity_cP": 100.0}), "my.toml")
    text = str(err.value)
    assert "my.toml: lubricant.viscosity_cP: unknown key" in text
    assert "did you mean 'viscosity_Pa_s'" in text


def test_unknown_key_in_a_subject_and_in_a_trial():
    subject = {
        "name": "A",
        "mass_kg": 70.0,
        "weight_kg": 70.0,
        "trials": [{"compartment_loads": ["a.csv"], "marker": "x.trc"}],
    }
    with pytest.raises(InputError) as err:
        parse_study(_study(subjects=[subject]))
    text = str(err.value)
    assert "subjects.0.weight_kg: unknown key" in text
    assert "subjects.0.trials.0.marker: unknown key; did you mean 'markers'" in text


def test_radius_given_in_millimetres_under_a_metre_key_is_rejected():
    implant = _implant()
    implant["medial"]["femur_radius_m"] = 38.0
    with pytest.raises(InputError, match=r"implant.medial.femur_radius_m: Input should be less"):
        parse_study(_study(implant=implant))


def test_tibial_radius_is_negative_concave_and_old_keys_name_the_new_ones():
    implant = _implant()
    implant["lateral"]["tibia_radius_m"] = 0.058
    with pytest.raises(InputError, match=r"implant.lateral.tibia_radius_m: Input should be less"):
        parse_study(_study(implant=implant))
    implant = _implant()
    implant["medial"]["tibia_radius_m"] = -0.030  # flatter than conforming: |R_t| < R_f
    with pytest.raises(InputError, match=r"implant.medial: .*\|R_t\| must exceed"):
        parse_study(_study(implant=implant))
    old = {"condyle_spacing_m": 0.044, "tibia_radius_medial_m": 0.058, **_implant()}
    with pytest.raises(InputError) as err:
        parse_study(_study(implant=old), "my.toml")
    assert (
        "my.toml: implant.tibia_radius_medial_m: this key is now implant.medial.tibia_radius_m "
        "(negative = concave)" in str(err.value)
    )


def test_study_overrides_are_validated_and_recorded(tmp_path):
    path = write_study(tmp_path, {"A": (70.0, ["a.csv"])})
    study = load_study(path)
    changed = study.with_overrides({"lubricant.viscosity_Pa_s": 0.2}, {})
    assert changed.config.lubricant.viscosity_Pa_s == 0.2
    assert study.config.lubricant.viscosity_Pa_s == 0.1  # the original is unchanged
    assert "overridden: lubricant.viscosity_Pa_s = 0.2" in changed.text
    assert changed.chain().tribo.viscosity_Pa_s == 0.2
    with pytest.raises(InputError, match=r"option --nodes \(solver.nodes\): Input should"):
        study.with_overrides({"solver.nodes": 3}, {"solver.nodes": "--nodes"})


def test_chain_defaults_are_the_papers_implant_and_the_numerics():
    from kneetribo.parameters import MARIAN2023, NUMERICS
    from kneetribo.study.config import chain_defaults

    chain = chain_defaults().chain()
    assert chain.implant.tibia_radius_m("medial") == MARIAN2023["tibia_radius_m"]
    assert chain.implant.contact_length_m("lateral") == MARIAN2023["contact_length_lateral_m"]
    assert chain.tribo.time.min_steps == NUMERICS["min_steps"] == 250
    assert chain.minimum_load_N == NUMERICS["minimum_load_N"]


def test_wrong_type_missing_values_and_duplicate_subjects():
    with pytest.raises(InputError, match="subjects.0.mass_kg"):
        parse_study(
            _study(
                subjects=[
                    {"name": "A", "mass_kg": "heavy", "trials": [{"compartment_loads": ["a.csv"]}]}
                ]
            )
        )
    implant = _implant()
    implant.pop("condyle_spacing_m")
    with pytest.raises(InputError, match="missing condyle_spacing_m"):
        parse_study(_study(implant=implant))
    twice = {"name": "A", "mass_kg": 70.0, "trials": [{"compartment_loads": ["a.csv"]}]}
    with pytest.raises(InputError, match="repeated: A"):
        parse_study(_study(subjects=[twice, twice]))
    with pytest.raises(InputError, match="exactly one of"):
        parse_study(
            _study(
                subjects=[
                    {
                        "name": "A",
                        "mass_kg": 70.0,
                        "trials": [{"compartment_loads": ["a.csv"], "markers": "b.trc"}],
                    }
                ]
            )
        )


@pytest.mark.parametrize(
    ("section", "key", "value", "named"),
    [
        ("lubricant", "viscosity_Pa_s", "thick", "(got 'thick', unit Pa s)"),
        ("solver", "newton_tolerance", "tight", "(got 'tight')"),  # no unit: none named
        ("solver", "min_steps", "many", "(got 'many')"),
        ("wear", "wear_factor_mm3_per_N_m", "x", "(got 'x', unit mm³/(N m))"),
    ],
)
def test_a_wrong_value_is_named_with_the_unit_of_its_key(section, key, value, named):
    with pytest.raises(InputError) as failure:
        parse_study(_study(**{section: {key: value}}))
    assert f"{section}.{key}: " in str(failure.value)
    assert str(failure.value).endswith(named)


def test_toml_syntax_error_and_missing_file_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[implant\n')
    with pytest.raises(InputError, match=r"bad.toml: not valid TOML.*line 2"):
        load_study(bad)
    path = write_study(tmp_path, {"A": (70.0, ["nowhere.csv"])})
    study = load_study(path)
    with pytest.raises(InputError, match=r"nowhere.csv.*no such file"):
        study.resolve("nowhere.csv", "subjects[A].trials[1].compartment_loads")


def test_data_prefix_resolves_into_the_example_data(shared_data):
    study = load_study(example_study_path())
    path = study.resolve("data:grand-challenge-dm/implant/tibial_insert_contact.stl", "x")
    assert path == (shared_data / "grand-challenge-dm/implant/tibial_insert_contact.stl").resolve()


def test_solver_keys_for_cavitation_start_and_layer_reach_the_tribo_stage(tmp_path):
    path = write_study(tmp_path, {"A": (70.0, ["a.csv"])})
    study = load_study(path)
    tribo = study.chain().tribo
    assert tribo.solver.cavitation == "jfo" and tribo.initial_separation_m is None
    assert tribo.elasticity == "half-space" and tribo.layer_thickness_m is None
    changed = study.with_overrides({"solver.cavitation": "penalty",
                                    "solver.initial_separation_m": 2e-6,
                                    "solver.elasticity": "layer",
                                    "solver.layer_thickness_m": 0.008}, {})
    tribo = changed.chain().tribo
    assert tribo.solver.cavitation == "penalty" and tribo.initial_separation_m == 2e-6
    assert tribo.elasticity == "layer" and tribo.layer_thickness_m == 0.008
    with pytest.raises(InputError, match="layer_thickness_m"):
        study.with_overrides({"solver.elasticity": "layer"}, {})
    with pytest.raises(InputError, match="cavitation"):
        study.with_overrides({"solver.cavitation": "reynolds"}, {})
    assert tribo.solver.grid == "auto"  # a gait cycle's run resolves it to "core"
    assert study.with_overrides({"solver.grid": "uniform"}, {}).chain().tribo.solver.grid == (
        "uniform"
    )
    with pytest.raises(InputError, match="grid"):
        study.with_overrides({"solver.grid": "fine"}, {})
    with pytest.raises(InputError, match="initial_separation_m"):
        study.with_overrides({"solver.initial_separation_m": -1e-6}, {})
