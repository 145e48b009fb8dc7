"""Ground reactions of a trial: measured plates read and checked, or predicted from the IK
solution (:mod:`kneetribo.msk.grf`), then written for OpenSim (low-passed) in the
``grf`` cache step.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np

from kneetribo.errors import InputError
from kneetribo.io.external_loads import ExternalLoadsSpec, read_external_loads
from kneetribo.io.sto import Table, read_sto, write_sto
from kneetribo.msk.cache import StepCache, StepResult
from kneetribo.msk.grf.predict import predict_external_loads
from kneetribo.msk.grf.settings import PREDICTION_VERSION
from kneetribo.msk.inputs import MeasuredGrf, PredictedGrf


@dataclass(frozen=True)
class PlateData:
    """Ground reactions as OpenSim reads them.

    Attributes
    ----------
    grf : Table
        The data (forces, points, torques per plate or foot).
    loads : ExternalLoadsSpec
        The ExternalLoads XML that maps its columns to the feet (``datafile``: the data).
    """

    grf: Table
    loads: ExternalLoadsSpec


def read_plates(ground: MeasuredGrf) -> PlateData:
    """The measured plates, checked against their ExternalLoads XML.

    Raises
    ------
    InputError
        No data file (neither ``grf_file`` nor the XML's ``datafile``); columns the XML
        names missing from the data.
    """
    loads = read_external_loads(ground.external_loads_file)
    grf_path = ground.grf_file if ground.grf_file else loads.datafile
    if grf_path is None:
        raise InputError(f"{loads.path}: no <datafile> and no --grf given")
    grf = read_sto(grf_path)
    loads = ExternalLoadsSpec(loads.path, loads.forces, grf_path, loads.lowpass_cutoff_hz)
    loads.check_against(grf)
    return PlateData(grf, loads)


@dataclass(frozen=True)
class PredictedPlates:
    """Ground reactions predicted from the kinematics (the ``grfpred`` cache step).

    Attributes
    ----------
    plates : PlateData
        The prediction in the form of measured plates (``predicted_grf.sto`` + XML).
    step : StepResult
    note : str
        Residual and floor height, for the run's summary.
    """

    plates: PlateData
    step: StepResult
    note: str


def predict_plates(
    cache: StepCache, *, model: Path, motion: Path, mass_kg: float, ground: PredictedGrf
) -> PredictedPlates:
    """Predict the ground reactions along the IK ``motion`` of the scaled ``model``."""
    work = partial(
        predict_external_loads,
        model=model,
        motion=motion,
        mass_kg=mass_kg,
        settings=ground.settings,
    )
    step = cache.run(
        "grfpred",
        {
            "model": model,
            "ik": motion,
            "settings": asdict(ground.settings),
            "version": PREDICTION_VERSION,
        },
        work,
    )
    loads = read_external_loads(step.folder / "predicted_external_loads.xml")
    grf = read_sto(loads.datafile)
    note = (
        "ground reactions predicted from the kinematics: residual force max "
        f"{step.info['residual_force_n']['max']:.1f} N, floor {step.info['floor_height_m']}"
    )
    return PredictedPlates(PlateData(grf, loads), step, note)


@dataclass(frozen=True)
class OpenSimLoads:
    """The ground reactions written for OpenSim (the ``grf`` cache step).

    Attributes
    ----------
    external_loads : Path
        ``external_loads.xml``; it names its data file relatively (``grf.sto``).
    data : Path
        ``grf.sto``, low-passed as asked.
    """

    external_loads: Path
    data: Path


def prepare_loads(cache: StepCache, plates: PlateData, cutoff_hz: float | None) -> OpenSimLoads:
    """The ground reactions for ID/SO/JR, forces and torques low-passed at ``cutoff_hz``."""
    step = cache.run(
        "grf",
        {"grf": Path(plates.loads.datafile), "xml": plates.loads.path, "cutoff": cutoff_hz},
        partial(_write_loads, plates=plates, cutoff_hz=cutoff_hz),
    )
    return OpenSimLoads(step.folder / "external_loads.xml", step.folder / "grf.sto")


def _write_loads(folder: Path, *, plates: PlateData, cutoff_hz: float | None) -> dict:
    filtered_loads(folder, plates.grf, plates.loads, cutoff_hz)
    return {}


def filtered_loads(
    folder: Path, grf: Table, loads: ExternalLoadsSpec, cutoff_hz: float | None
) -> Path:
    """External-loads XML (and data file) for OpenSim, the wrench low-passed if asked.

    Forces and free torques are filtered with a zero-lag 4th-order Butterworth; the centre of
    pressure is left as is (it is undefined, and wild, while the foot is off the plate, and
    OpenSim multiplies it by a near-zero force there).
    """
    from scipy.signal import butter, filtfilt

    data = grf.data.copy()
    if cutoff_hz is not None:
        rate = 1.0 / float(np.median(np.diff(grf.time_s)))
        b, a = butter(2, cutoff_hz / (0.5 * rate))
        columns = set()
        for force in loads.forces:
            columns.update(force.columns("force"))
            if force.torque_identifier:
                columns.update(force.columns("torque"))
        for label in columns:
            if grf.has(label):
                j = grf.labels.index(label)
                data[:, j] = filtfilt(b, a, data[:, j])
    write_sto(folder / "grf.sto", grf.time_s, data, grf.labels, name="grf")
    tree = ET.parse(loads.path)
    root = tree.getroot()
    node = root if root.tag == "ExternalLoads" else root.find("ExternalLoads")
    datafile = node.find("datafile")
    if datafile is None:
        datafile = ET.SubElement(node, "datafile")
    datafile.text = "grf.sto"
    tree.write(folder / "external_loads.xml", xml_declaration=True, encoding="UTF-8")
    return folder / "external_loads.xml"
