"""The study file: a validated TOML description of subjects, implant, lubricant and settings.

A study lists subjects (trials, mass, side), the implant geometry (measured from STL or
given), lubricant, materials, roughness and asperity set, and the solver and
musculoskeletal settings. Every key carries its unit in its name (``viscosity_Pa_s``,
``rms_m``); the file is validated with pydantic, and an unknown key, a missing one or a value
outside its physical range (e.g. a radius in millimetres under a ``_m`` key) is an
:class:`~kneetribo.errors.InputError` that names the file and the key.

Paths are relative to the study file's folder; a path starting with ``data:`` names a file
of the example data (``$KNEETRIBO_DATA``, or fetched, see :mod:`kneetribo.data`).

Example::

    name = "my-study"
    [implant]
    femoral_stl = "data:grand-challenge-dm/implant/femoral_component_contact.stl"
    tibial_stl = "data:grand-challenge-dm/implant/tibial_insert_contact.stl"
    [lubricant]
    viscosity_Pa_s = 0.1
    [[subjects]]
    name = "DM"
    mass_kg = 70.0
    side = "right"
    max_cycles = 8
    [[subjects.trials]]
    markers = "data:grand-challenge-dm/motion/DM_ngait_tmf_slow1_new.trc"
    external_loads = "data:grand-challenge-dm/motion/DM_ngait_tmf_slow1_external_loads.xml"
    grf = "data:grand-challenge-dm/motion/DM_ngait_tmf_slow1_grf_filt.sto"

An implant given by its values instead of STLs (one table per compartment; the tibial radius
is signed, negative = concave, docs/glossary.md)::

    [implant]
    condyle_spacing_m = 0.044
    [implant.medial]
    femur_radius_m = 0.038
    tibia_radius_m = -0.058
    contact_length_m = 0.0283
    [implant.lateral]
    femur_radius_m = 0.038
    tibia_radius_m = -0.058
    contact_length_m = 0.0273

The pydantic models of the sections and their validation are in
:mod:`kneetribo.study.config_models`; this module holds the loaded :class:`Study` (paths,
file checks, the chain's builders) and :func:`load_study`.

Defaults (and their descriptions) are the parameter sets of :mod:`kneetribo.parameters`
(:data:`~kneetribo.parameters.MARIAN2023`, :data:`~kneetribo.parameters.NUMERICS`). The
commands that run the chain read a study's chain sections
(:class:`~kneetribo.study.config_models.ChainConfig`) with ``--study`` and override single
values with their flags (:meth:`Study.with_overrides`).
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from kneetribo.cycles import COMPARTMENTS
from kneetribo.errors import InputError
from kneetribo.study.config_models import ChainConfig, parse_study


class Study:
    """A loaded study: the validated configuration, its file and resolved paths.

    ``config`` is a :class:`~kneetribo.study.config_models.StudyConfig`, or a
    :class:`~kneetribo.study.config_models.ChainConfig` alone for the commands
    that run the chain without a study file (:func:`chain_defaults`).
    """

    def __init__(self, config: ChainConfig, path: Path | None, text: str):
        self.config = config
        self.path = path
        self.text = text

    @property
    def where(self) -> str:
        """The study file, for messages (``"defaults"`` without one)."""
        return str(self.path) if self.path is not None else "defaults"

    @property
    def folder(self) -> Path:
        return self.path.parent if self.path is not None else Path.cwd()

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()

    @property
    def side(self) -> str:
        """The knee side of the first subject (``"right"`` without subjects)."""
        subjects = getattr(self.config, "subjects", None)
        return subjects[0].side if subjects else "right"

    def resolve(self, value: str, key: str) -> Path:
        """A path of the study file: ``data:`` → example data; else relative to the file."""
        if value.startswith("data:"):
            from kneetribo.data import example_file

            relative = Path(value[len("data:") :])
            if relative.is_absolute() or ".." in relative.parts:
                raise InputError(
                    f"{self.where}: {key} = {value!r}: a data: path names a file inside the "
                    "example data folder (no '..', not absolute)"
                )
            path = example_file(relative.as_posix())
        else:
            path = Path(value).expanduser()
            if not path.is_absolute():
                path = self.folder / path
                # a relative path stays in the study's folder: a study copied elsewhere, or
                # run on a cluster, then finds all it names (absolute paths say they do not)
                if not path.resolve().is_relative_to(self.folder.resolve()):
                    raise InputError(
                        f"{self.where}: {key} = {value!r}: a relative path must stay inside "
                        f"the study's folder {self.folder}; give an absolute path or data:"
                    )
        if not path.exists():
            raise InputError(f"{self.where}: {key} = {value!r}: no such file ({path})")
        if path.is_dir():
            raise InputError(
                f"{self.where}: {key} = {value!r}: {path} is a folder, expected a file"
            )
        return path.resolve()

    def input_files(self) -> list[tuple[str, str, Path]]:
        """Every file the study names: ``(key, kind, resolved path)``.

        Kinds: ``stl``, ``trc``, ``c3d``, ``sto``, ``external_loads``, ``osim``, ``loads_csv``,
        ``knee_reaction``, ``asperity_sets``.
        """
        files = []
        implant = self.config.implant
        for key in ("femoral_stl", "tibial_stl"):
            value = getattr(implant, key, None)
            if value:
                files.append((f"implant.{key}", "stl", self.resolve(value, f"implant.{key}")))
        for subject in getattr(self.config, "subjects", []):
            for k, trial in enumerate(subject.trials, start=1):
                where = f"subjects[{subject.name}].trials[{k}]"
                single = {
                    "markers": "c3d" if str(trial.markers).lower().endswith(".c3d") else "trc",
                    "grf": "sto",
                    "external_loads": "external_loads",
                    "static": "trc",
                    "subject_model": "osim",
                }
                for field_name, kind in single.items():
                    value = getattr(trial, field_name)
                    if value:
                        key = f"{where}.{field_name}"
                        files.append((key, kind, self.resolve(value, key)))
                for field_name, kind in (
                    ("compartment_loads", "loads_csv"),
                    ("knee_reaction", "knee_reaction"),
                ):
                    for n, value in enumerate(getattr(trial, field_name) or [], start=1):
                        key = f"{where}.{field_name}[{n}]"
                        files.append((key, kind, self.resolve(value, key)))
        roughness = self.config.roughness
        if roughness.asperity_set_file:
            key = "roughness.asperity_set_file"
            files.append((key, "asperity_sets", self.resolve(roughness.asperity_set_file, key)))
        return files

    def check_inputs(self) -> list[str]:
        """Read every file the study names with its reader, and look up every named set.

        Returns one line per problem (empty: all good); each names the key and the file.
        A file is read, not only found: ``markers = "/etc/passwd"`` is refused here.
        """
        problems = []
        try:
            files = self.input_files()
        except InputError as exc:
            return [str(exc)]
        for key, kind, path in files:
            try:
                _read_as(kind, path)
            except InputError as exc:
                problems.append(f"{self.where}: {key}: {exc}")
        try:
            self.asperity_parameters()
        except InputError as exc:
            problems.append(str(exc))
        return problems

    def settings_json(self) -> str:
        """The validated study with defaults filled in, as JSON (provenance)."""
        return json.dumps(self.config.model_dump(mode="json"), sort_keys=True)

    def with_overrides(self, overrides: dict[str, Any], names: dict[str, str] | None = None):
        """A copy with values replaced, ``{"lubricant.viscosity_Pa_s": 0.2, …}``, validated.

        ``names`` maps a key to what the user typed (``--viscosity``) for the messages.
        The overrides are appended to the study text as a comment (provenance, checksum).
        """
        if not overrides:
            return self
        names = names or {}
        data = self.config.model_dump(exclude_none=True)
        for key, value in overrides.items():
            section, _, field_name = key.rpartition(".")
            target = data
            for part in section.split(".") if section else []:
                target = target.setdefault(part, {})
            target[field_name] = value
        try:
            config = type(self.config).model_validate(data)
        except ValidationError as exc:
            lines = []
            for err in exc.errors():
                key = ".".join(str(p) for p in err["loc"])
                given = names.get(key)
                what = f"option {given} ({key})" if given else f"{self.where}: {key}"
                lines.append(f"{what}: {err['msg']} (got {err.get('input')!r})")
            raise InputError("\n".join(lines)) from None
        comment = "".join(
            f"\n# overridden: {k} = {v!r} ({names.get(k, 'given')})" for k, v in overrides.items()
        )
        return Study(config, self.path, self.text + comment)

    # ---------------------------------------------------------------- builders

    def implant(self, side: str | None = None):
        """:class:`~kneetribo.stages.implant.ImplantGeometry` for a knee side."""
        from kneetribo.stages.implant import CompartmentGeometry, ImplantGeometry

        side = side or self.side
        cfg = self.config.implant
        if cfg.femoral_stl:
            geometry = ImplantGeometry.from_stl(
                self.resolve(cfg.femoral_stl, "implant.femoral_stl"),
                self.resolve(cfg.tibial_stl, "implant.tibial_stl"),
                side=side,
            )
            if cfg.condyle_spacing_m is not None:
                geometry = replace(geometry, condyle_spacing_m=cfg.condyle_spacing_m)
            return geometry
        return ImplantGeometry(
            **{c: CompartmentGeometry(**getattr(cfg, c).model_dump()) for c in COMPARTMENTS},
            condyle_spacing_m=cfg.condyle_spacing_m,
            side=side,
            provenance=f"given in {self.where}",
        )

    def asperity_parameters(self):
        """The Greenwood–Tripp set: from ``asperity_set_file`` if given, else built-in."""
        from kneetribo.parameters import asperity_set

        cfg = self.config.roughness
        if cfg.asperity_set_file:
            from kneetribo.study.calibration import read_asperity_sets

            path = self.resolve(cfg.asperity_set_file, "roughness.asperity_set_file")
            sets = read_asperity_sets(path)
            if cfg.asperity_set not in sets:
                raise InputError(
                    f"{self.where}: roughness.asperity_set = {cfg.asperity_set!r} is not in "
                    f"{path} (it has {', '.join(sorted(sets))})"
                )
            return sets[cfg.asperity_set]
        try:
            return asperity_set(cfg.asperity_set)
        except ValueError as exc:
            raise InputError(f"{self.where}: roughness.asperity_set: {exc}") from None

    def msk_settings(self, side: str | None = None):
        """The stage-1 :class:`~kneetribo.msk.pipeline.MskSettings` for a knee side."""
        from kneetribo.msk.pipeline import MskSettings

        m = self.config.msk
        return MskSettings(
            side=side or self.side,
            activation_exponent=m.activation_exponent,
            lowpass_hz=m.lowpass_hz,
            grf_lowpass_hz=m.grf_lowpass_hz,
            reserve_optimal_force_nm=m.reserve_optimal_force_nm,
            residual_optimal_force_n=m.residual_optimal_force_n,
            knee_model=m.knee_model,
            knee_muscle_coupling=m.knee_muscle_coupling,
            recruitment=m.recruitment,
        )

    def tribo_stage(self):
        """The :class:`~kneetribo.stages.tribo.TriboContactStage` of this study."""
        from kneetribo.solvers.ehl.contact import SolverSettings, TimeSettings
        from kneetribo.stages.tribo import TriboContactStage

        c = self.config
        return TriboContactStage(
            femur_youngs_modulus_Pa=c.materials.femur_youngs_modulus_Pa,
            femur_poisson_ratio=c.materials.femur_poisson_ratio,
            tibia_youngs_modulus_Pa=c.materials.tibia_youngs_modulus_Pa,
            tibia_poisson_ratio=c.materials.tibia_poisson_ratio,
            viscosity_Pa_s=c.lubricant.viscosity_Pa_s,
            density_kg_per_m3=c.lubricant.density_kg_per_m3,
            roughness_rms_m=c.roughness.rms_m,
            asperity_set_name=c.roughness.asperity_set,
            asperity_parameters=self.asperity_parameters(),
            solid_friction_coefficient=c.roughness.solid_friction_coefficient,
            solver=SolverSettings(
                nodes=c.solver.nodes,
                cavitation=c.solver.cavitation,
                grid=c.solver.grid,
                kernels=c.solver.kernels,
            ),
            initial_separation_m=c.solver.initial_separation_m,
            elasticity=c.solver.elasticity,
            layer_thickness_m=c.solver.layer_thickness_m,
            time=TimeSettings(
                min_steps=c.solver.min_steps,
                relative_tolerance=c.solver.relative_tolerance,
                newton_tolerance=c.solver.newton_tolerance,
            ),
        )

    def chain(self, side: str | None = None, implant=None):
        """The :class:`~kneetribo.chain.KneeTriboChain` of this study for a knee side."""
        from kneetribo.chain import KneeTriboChain

        c = self.config
        side = side or self.side
        return KneeTriboChain(
            implant=implant if implant is not None else self.implant(side),
            tribo=self.tribo_stage(),
            msk_settings=self.msk_settings(side),
            kinematics_cutoff_hz=c.solver.kinematics_cutoff_hz,
            minimum_load_N=c.solver.minimum_load_N,
            wear=self.wear_stage(),
        )

    def wear_stage(self):
        """The :class:`~kneetribo.stages.wear.WearStage` of the ``[wear]`` section, or None."""
        from kneetribo.physics.wear import wear_factor_m3_per_N_m
        from kneetribo.stages.wear import WearStage

        w = self.config.wear
        if w is None:
            return None
        try:
            return WearStage(
                wear_factor_m3_per_N_m=float(wear_factor_m3_per_N_m(w.wear_factor_mm3_per_N_m)),
                cross_shear_law=w.cross_shear_law,
            )
        except ValueError as exc:
            raise InputError(f"{self.where}: wear: {exc}") from None


def _read_as(kind: str, path: Path) -> None:
    """Read a study input with the reader of its kind (``InputError`` if it is not one)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. the TRC reader's note on empty markers
        if kind == "stl":
            from kneetribo.io.stl import read_stl

            read_stl(path)
        elif kind == "trc":
            from kneetribo.io.trc import read_trc

            read_trc(path)
        elif kind == "c3d":
            from kneetribo.io.c3d import read_c3d

            read_c3d(path)
        elif kind in ("sto", "knee_reaction") and path.suffix.lower() in (".sto", ".mot"):
            from kneetribo.io.sto import read_sto

            read_sto(path)
        elif kind == "knee_reaction":
            _read_netcdf(path)
        elif kind == "external_loads":
            from kneetribo.io.external_loads import read_external_loads

            read_external_loads(path)
        elif kind == "loads_csv":
            from kneetribo.io.cycle_files import read_loads_csv

            read_loads_csv(path)
        elif kind == "osim":
            _read_xml(path, root="OpenSimDocument")
        elif kind == "asperity_sets":
            from kneetribo.study.calibration import read_asperity_sets

            read_asperity_sets(path)


def _read_xml(path: Path, root: str) -> None:
    import xml.etree.ElementTree as ET

    try:
        tag = ET.parse(path).getroot().tag
    except (ET.ParseError, OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not an XML file ({exc})") from None
    if tag != root:
        raise InputError(f"{path}: expected an <{root}> document, found <{tag}>")


def _read_netcdf(path: Path) -> None:
    try:
        import xarray as xr

        xr.open_dataset(path).close()
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a NetCDF file ({' '.join(str(exc).split())})") from None


def chain_defaults() -> Study:
    """The chain's settings without a study file: the paper's implant and parameter sets."""
    return Study(ChainConfig(), None, "")


def load_study(path: str | Path) -> Study:
    """Read and validate a study TOML file.

    Raises
    ------
    InputError
        Unreadable file, TOML syntax error (with its line), unknown keys (with the closest
        known one), values out of range or of the wrong type — each naming the key.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the study file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    return Study(parse_study(data, str(path)), path.resolve(), text)


def example_study_path() -> Path:
    """The built-in example study (DM treadmill, subject01, knee-healthy; the DM implant)."""
    from importlib.resources import files

    return Path(str(files("kneetribo.study").joinpath("example_study.toml")))
