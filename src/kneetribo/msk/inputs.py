"""The inputs of one stage-1 run: the trial and subject, and where the ground reactions
come from (measured plates or a prediction from the kinematics).

:func:`inputs_from_options` turns the flat keyword form used by the command line and the
study tasks (``grf_file``, ``external_loads_file``, ``predict_grf``, …) into these objects.
A ``.c3d`` trial is converted first (:func:`convert_c3d_trial`): its markers to a TRC and,
unless plates are given or predicted, its force platforms to a GRF table + ExternalLoads XML.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kneetribo.errors import InputError
from kneetribo.msk import gait_cycles as gc
from kneetribo.msk.grf.settings import GrfSettings


def _path(value: str | os.PathLike | None) -> Path | None:
    return None if value is None else Path(value)


@dataclass(frozen=True)
class TrialInputs:
    """A walking trial and what is known of its subject.

    Attributes
    ----------
    markers_trc : Path
        Marker trajectories of the walking trial.
    mass_kg : float
        Subject mass [kg] (> 0; checked on construction).
    static_trc : Path or None
        Static (standing) trial for scaling and marker placement.
    subject_model : Path or None
        Without a static trial: an OpenSim model of the subject that carries the trial's
        markers (DM.osim). If absent, ``$KNEETRIBO_DATA/grand-challenge-dm/model/DM.osim``
        is used when the trial's markers are DM's.
    height_m : float or None
        Subject height [m] (recorded).
    generic_model : Path or None
        Default: Rajagopal 2016 from the example data.
    """

    markers_trc: Path
    mass_kg: float
    static_trc: Path | None = None
    subject_model: Path | None = None
    height_m: float | None = None
    generic_model: Path | None = None

    def __post_init__(self):
        gc.body_weight_n(self.mass_kg)  # validates the mass
        object.__setattr__(self, "markers_trc", Path(self.markers_trc))
        for name in ("static_trc", "subject_model", "generic_model"):
            object.__setattr__(self, name, _path(getattr(self, name)))


@dataclass(frozen=True)
class MeasuredGrf:
    """Force plates: the ExternalLoads XML that maps them to the feet, and their data.

    Attributes
    ----------
    external_loads_file : Path
        OpenSim ExternalLoads XML.
    grf_file : Path or None
        Force-plate data (``.mot``/``.sto``); None: the XML's ``datafile``.
    """

    external_loads_file: Path
    grf_file: Path | None = None

    def __post_init__(self):
        object.__setattr__(self, "external_loads_file", Path(self.external_loads_file))
        object.__setattr__(self, "grf_file", _path(self.grf_file))


@dataclass(frozen=True)
class PredictedGrf:
    """No plates: the ground reactions are predicted from the IK solution
    (:mod:`kneetribo.msk.grf`; the cycles then come from heel-marker events).

    Attributes
    ----------
    settings : GrfSettings
        Options of the prediction (friction coefficient, contact ramps, floor).
    """

    settings: GrfSettings = field(default_factory=GrfSettings)


#: Where a run's ground reactions come from.
GroundReactions = MeasuredGrf | PredictedGrf


def inputs_from_options(**options: Any) -> tuple[TrialInputs, GroundReactions]:
    """Trial and ground-reaction source from the flat keyword form.

    Keywords: ``trial_trc`` and ``mass_kg`` (required), ``grf_file``,
    ``external_loads_file``, ``static_trc``, ``subject_model``, ``height_m``,
    ``generic_model``, ``predict_grf`` (used only without ``external_loads_file``: plates
    given win), ``grf_settings`` (a :class:`GrfSettings` for the prediction) and
    ``c3d_dir`` (where a ``.c3d`` trial is converted; see :func:`convert_c3d_trial`).

    A ``trial_trc`` ending in ``.c3d`` gives the markers and, without
    ``external_loads_file`` and ``predict_grf``, the force plates too; a ``static_trc``
    ending in ``.c3d`` gives its markers.

    Raises
    ------
    InputError
        Mass not positive; ``grf_file`` without ``external_loads_file``; no plates and no
        prediction asked for (a C3D without force platforms included).
    TypeError
        An unknown keyword.
    """
    options = dict(options)
    grf_file = options.pop("grf_file", None)
    external_loads_file = options.pop("external_loads_file", None)
    predict = bool(options.pop("predict_grf", False))
    grf_settings = options.pop("grf_settings", None)
    c3d_dir = options.pop("c3d_dir", None)
    markers = Path(options.pop("trial_trc"))
    if external_loads_file is None and grf_file is not None:
        raise InputError("--grf needs --external-loads (the XML that maps plates to feet)")
    if markers.suffix.lower() == ".c3d":
        converted = convert_c3d_trial(
            markers, c3d_dir, plates=external_loads_file is None and not predict
        )
        markers = converted.trc
        if converted.grf is not None:
            grf_file, external_loads_file = converted.grf.grf, converted.grf.external_loads
    static = options.get("static_trc")
    if static is not None and Path(static).suffix.lower() == ".c3d":
        options["static_trc"] = convert_c3d_trial(static, c3d_dir, plates=False).trc
    trial = TrialInputs(markers_trc=markers, **_trial_options(options))
    if external_loads_file is not None:
        return trial, MeasuredGrf(external_loads_file, grf_file)
    if not predict:
        raise InputError(
            "no ground reactions given: pass --grf and --external-loads, or predict them "
            "from the kinematics (--predict-grf)"
        )
    return trial, PredictedGrf(grf_settings or GrfSettings())


@dataclass(frozen=True)
class C3dTrial:
    """A ``.c3d`` trial converted for stage 1 (:func:`convert_c3d_trial`).

    Attributes
    ----------
    c3d : Path
        The C3D file.
    trc : Path
        Its markers in OpenSim's frame (``<folder>/<stem>.trc``).
    grf : OpenSimGrf or None
        Its force plates (``<stem>_grf.sto`` + ``<stem>_external_loads.xml``, each contact
        applied to the foot on the plate), when asked for.
    vertical : str
        The lab's up axis and where it came from (e.g. ``+z from FORCE_PLATFORM:CORNERS``).
    """

    c3d: Path
    trc: Path
    grf: Any
    vertical: str


def default_c3d_dir(c3d: Path) -> Path:
    """Where a C3D is converted when no folder is given: ``<cache>/c3d/<content hash>``
    (:func:`kneetribo.data.cache_root`), shared by every run of the same file."""
    from kneetribo.cache import file_digest
    from kneetribo.data import cache_root

    return cache_root() / "c3d" / file_digest(c3d)[:16]


def convert_c3d_trial(
    c3d: str | os.PathLike, folder: str | os.PathLike | None = None, *, plates: bool = True
) -> C3dTrial:
    """Write a C3D's markers (and, if ``plates``, its force plates) as OpenSim files.

    Markers and plates get the same rotation into OpenSim's frame
    (:func:`kneetribo.io.c3d.read_c3d`,
    :func:`kneetribo.io.c3d_plates.read_c3d_force_plates`); the files go into ``folder``
    (default :func:`default_c3d_dir`), made absolute.

    Raises
    ------
    InputError
        The C3D cannot be read; ``plates`` asked for but the C3D has none (the message
        suggests ``--grf``/``--external-loads`` or ``--predict-grf``).
    """
    from kneetribo.io import c3d as c3d_io
    from kneetribo.io import c3d_plates
    from kneetribo.io.trc import write_trc

    c3d = Path(c3d).resolve()
    folder = Path(folder).resolve() if folder is not None else default_c3d_dir(c3d)
    markers = c3d_io.read_c3d(c3d)
    meta = markers.metadata
    vertical = f"{meta['lab_vertical_axis']} from {meta['lab_vertical_axis_source']}"
    folder.mkdir(parents=True, exist_ok=True)
    trc = write_trc(folder / f"{c3d.stem}.trc", markers)
    grf = None
    if plates:
        if c3d_io.force_plate_count(c3d) == 0:
            raise InputError(
                f"{c3d}: the C3D has no force platforms (FORCE_PLATFORM:USED is 0 or absent): "
                "pass --grf and --external-loads, or predict the ground reactions from the "
                "kinematics (--predict-grf)"
            )
        grf = c3d_plates.write_opensim_grf(
            c3d_plates.read_c3d_force_plates(c3d), markers, folder, c3d.stem
        )
    return C3dTrial(c3d, trc.resolve(), grf, vertical)


def _trial_options(options: Mapping[str, Any]) -> dict[str, Any]:
    known = {"mass_kg", "static_trc", "subject_model", "height_m", "generic_model"}
    unknown = sorted(set(options) - known)
    if unknown:
        raise TypeError(f"unknown stage-1 option(s): {', '.join(unknown)}")
    if "mass_kg" not in options:
        raise TypeError("stage 1 needs mass_kg")
    return dict(options)


__all__ = [
    "C3dTrial",
    "GroundReactions",
    "MeasuredGrf",
    "PredictedGrf",
    "TrialInputs",
    "convert_c3d_trial",
    "inputs_from_options",
]
