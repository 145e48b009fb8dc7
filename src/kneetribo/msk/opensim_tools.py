"""Common ground of the thin wrappers around OpenSim 4.6's tools: the lazy import, the log
of each step, running a tool, and small model queries.

The tools themselves live with their step: :mod:`kneetribo.msk.scaling` (ScaleTool),
:mod:`kneetribo.msk.inverse_kinematics`, :mod:`kneetribo.msk.inverse_dynamics`,
:mod:`kneetribo.msk.static_optimization` and :mod:`kneetribo.msk.joint_reaction`
(AnalyzeTool with StaticOptimization / JointReaction).

Every tool writes an XML setup file next to its outputs and runs from it, so that each
step can be rerun by hand in the OpenSim GUI or ``opensim-cmd``. OpenSim's log of the step
goes to ``opensim.log`` in the step's folder; when a tool fails, the exception carries the
tail of that log.

OpenSim pitfalls met here (see also the project's findings notes):

- ScaleTool prefixes the setup file's folder to the file names it reads, even absolute
  ones: all inputs are given relative to the setup file (copied next to it).
- ScaleTool's time range needs t0 < t1; its marker placer deletes markers missing from the
  static frames.
- An AnalyzeTool built only in code fails to find its states; it is written to XML and
  loaded back.

References
----------
.. [1] Delp SL et al. (2007). OpenSim: open-source software to create and analyze dynamic
   simulations of movement. IEEE Trans Biomed Eng 54(11):1940–1950.
.. [2] Seth A et al. (2018). OpenSim: simulating musculoskeletal dynamics and neuromuscular
   control to study human and animal movement. PLoS Comput Biol 14(7):e1006223.
.. [3] Rajagopal A et al. (2016). Full-body musculoskeletal model for muscle-driven
   simulation of human gait. IEEE Trans Biomed Eng 63(10):2068–2079.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

#: Components of OpenSim-JAM that plain OpenSim cannot load (DM.osim uses them).
JAM_COMPONENTS = (
    "Blankevoort1991Ligament",
    "Smith2018ArticularContactForce",
    "Smith2018ContactMesh",
)


class OpenSimToolError(RuntimeError):
    """An OpenSim tool failed; the message holds the tool's own log lines and the log path."""


def import_opensim():
    """Import OpenSim lazily (the numerical core of kneetribo never needs it)."""
    try:
        import opensim
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise OpenSimToolError(
            "stage 1 needs OpenSim 4.6: pip install 'kneetribo[msk]' (opensim==4.6)"
        ) from exc
    # Missing display meshes (.vtp) and similar notices would flood the terminal; the
    # tools' own logs go to a file at "info" level (see opensim_log).
    if opensim.Logger.shouldLog(opensim.Logger.Level_Info):
        opensim.Logger.setLevelString("error")
    return opensim


@contextlib.contextmanager
def console_to(log: Path):
    """Send what C++ writes on this process's stdout and stderr (OpenSim's console sink, the
    tools' "MODEL: …" summaries, missing-mesh warnings) to ``log`` while the block runs;
    Python's own streams are flushed first so that nothing already written is misplaced."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = [os.dup(fd) for fd in (1, 2)]
    try:
        with open(log, "ab") as target:
            for fd in (1, 2):
                os.dup2(target.fileno(), fd)
            yield log
    finally:
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)


@contextlib.contextmanager
def opensim_log(folder: Path, level: str = "warn"):
    """Send OpenSim's log to ``folder/opensim.log`` while the block runs, its console output
    included (:func:`console_to`): the terminal shows kneetribo's own lines only.

    "warn" still records what matters (failed optimiser frames, assembly failures, errors).
    """
    osim = import_opensim()
    log = folder / "opensim.log"
    osim.Logger.removeFileSink()
    osim.Logger.setLevelString(level)
    try:
        with console_to(log):
            yield log
    finally:
        osim.Logger.setLevelString("error")


def last_log_line(log: Path) -> str:
    """The last non-empty line of an OpenSim log, for a one-line error message."""
    if not log.is_file():
        return "(no OpenSim log)"
    lines = [line.strip() for line in log.read_text(errors="replace").splitlines()]
    return next((line for line in reversed(lines) if line), "(empty OpenSim log)")


def run_tool(tool, name: str, log: Path) -> None:
    try:
        ok = tool.run()
    except Exception as exc:
        raise OpenSimToolError(
            f"OpenSim {name} failed: {' '.join(str(exc).split())} (OpenSim log: {log})"
        ) from exc
    if ok is False:
        raise OpenSimToolError(
            f"OpenSim {name} reported failure: {last_log_line(log)} (OpenSim log: {log})"
        )


def link_or_copy(source: Path, folder: Path, name: str | None = None) -> str:
    """Put an input next to a setup file; return the name relative to it."""
    target = folder / (name or source.name)
    if not target.exists():
        link = source.resolve()
        inside = os.path.relpath(link, folder.resolve())
        if not inside.startswith(".."):
            # a file of the same (temporary) step folder: a relative link survives the
            # rename of the folder into place, an absolute one would dangle
            link = Path(inside)
        try:
            os.symlink(link, target)
        except OSError:
            shutil.copyfile(source, target)
    return target.name


def strip_jam_components(source: Path, target: Path) -> int:
    """Write a copy of an OpenSim-JAM model without the JAM-only components.

    Returns
    -------
    int
        Number of removed elements (DM.osim: 149 ligaments + 2 contact forces + 3 meshes).
    """
    tree = ET.parse(source)
    removed = 0
    for parent in tree.getroot().iter():
        for child in list(parent):
            if child.tag in JAM_COMPONENTS:
                parent.remove(child)
                removed += 1
    tree.write(target)
    return removed


def body_frames_in_ground(model_path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Origin [m] and rotation matrix of every body in ground, at the default pose."""
    osim = import_opensim()
    model = osim.Model(str(model_path))
    state = model.initSystem()
    frames = {}
    for i in range(model.getBodySet().getSize()):
        body = model.getBodySet().get(i)
        transform = body.getTransformInGround(state)
        rotation = transform.R()
        matrix = np.array([[rotation.get(r, c) for c in range(3)] for r in range(3)])
        frames[body.getName()] = (transform.p().to_numpy().copy(), matrix)
    return frames


def model_markers(model_path: Path) -> dict[str, tuple[str, np.ndarray]]:
    """Markers of a model: name → (parent body name, location in that body [m])."""
    osim = import_opensim()
    model = osim.Model(str(model_path))
    markers = {}
    for i in range(model.getMarkerSet().getSize()):
        marker = model.getMarkerSet().get(i)
        parent = marker.getParentFrameName().split("/")[-1]
        markers[marker.getName()] = (parent, marker.get_location().to_numpy().copy())
    return markers


def write_marker_set(path: Path, markers: dict[str, tuple[str, np.ndarray]]) -> None:
    """Write an OpenSim MarkerSet XML file (locations in the bodies' frames [m])."""
    root = ET.Element("OpenSimDocument", Version="40000")
    objects = ET.SubElement(ET.SubElement(root, "MarkerSet", name="markerset"), "objects")
    for name, (body, location) in markers.items():
        element = ET.SubElement(objects, "Marker", name=name)
        ET.SubElement(element, "socket_parent_frame").text = f"/bodyset/{body}"
        ET.SubElement(element, "location").text = " ".join(f"{v:.8f}" for v in location)
        ET.SubElement(element, "fixed").text = "false"
    ET.ElementTree(root).write(path, xml_declaration=True, encoding="UTF-8")


def analyze_setup(
    folder: Path,
    name: str,
    *,
    model: Path,
    motion: Path,
    external_loads: Path,
    time_range: tuple[float, float],
    lowpass_hz: float,
    analysis: ET.Element,
) -> Path:
    root = ET.Element("OpenSimDocument", Version="40000")
    tool = ET.SubElement(root, "AnalyzeTool", name=name)
    ET.SubElement(tool, "model_file").text = str(model)
    ET.SubElement(tool, "replace_force_set").text = "false"
    ET.SubElement(tool, "force_set_files")
    ET.SubElement(tool, "results_directory").text = str(folder)
    ET.SubElement(tool, "output_precision").text = "10"
    ET.SubElement(tool, "initial_time").text = f"{time_range[0]:.6f}"
    ET.SubElement(tool, "final_time").text = f"{time_range[1]:.6f}"
    ET.SubElement(tool, "solve_for_equilibrium_for_auxiliary_states").text = "false"
    ET.SubElement(tool, "maximum_number_of_integrator_steps").text = "20000"
    ET.SubElement(tool, "maximum_integrator_step_size").text = "1"
    ET.SubElement(tool, "minimum_integrator_step_size").text = "1e-08"
    ET.SubElement(tool, "integrator_error_tolerance").text = "1e-05"
    analyses = ET.SubElement(ET.SubElement(tool, "AnalysisSet", name="Analyses"), "objects")
    analyses.append(analysis)
    ET.SubElement(ET.SubElement(tool, "ControllerSet", name="Controllers"), "objects")
    ET.SubElement(tool, "external_loads_file").text = str(external_loads)
    ET.SubElement(tool, "states_file")
    ET.SubElement(tool, "coordinates_file").text = str(motion)
    ET.SubElement(tool, "speeds_file")
    ET.SubElement(tool, "lowpass_cutoff_frequency_for_coordinates").text = f"{lowpass_hz:g}"
    setup = folder / f"setup_{name}.xml"
    ET.ElementTree(root).write(setup, xml_declaration=True, encoding="UTF-8")
    return setup


def analysis_element(kind: str, time_range: tuple[float, float]) -> ET.Element:
    """An AnalyzeTool analysis ``<kind name="kind">`` on over ``time_range``, every frame,
    coordinates in degrees; the caller appends the analysis's own settings."""
    analysis = ET.Element(kind, name=kind)
    ET.SubElement(analysis, "on").text = "true"
    ET.SubElement(analysis, "start_time").text = f"{time_range[0]:.6f}"
    ET.SubElement(analysis, "end_time").text = f"{time_range[1]:.6f}"
    ET.SubElement(analysis, "step_interval").text = "1"
    ET.SubElement(analysis, "in_degrees").text = "true"
    return analysis


def run_analysis(
    folder: Path,
    name: str,
    *,
    analysis: ET.Element,
    model: Path,
    motion: Path,
    external_loads: Path,
    time_range: tuple[float, float],
    lowpass_hz: float,
) -> Path:
    """Write ``setup_<name>.xml`` (:func:`analyze_setup`) and run the AnalyzeTool from it.

    Returns the step's OpenSim log (outputs are ``<name>_<analysis>_*.sto`` in ``folder``).
    """
    osim = import_opensim()
    setup = analyze_setup(
        folder,
        name,
        model=model,
        motion=motion,
        external_loads=external_loads,
        time_range=time_range,
        lowpass_hz=lowpass_hz,
        analysis=analysis,
    )
    with opensim_log(folder) as log:
        run_tool(osim.AnalyzeTool(str(setup)), f"AnalyzeTool ({analysis.tag})", log)
    return log


def require_output(path: Path, tool: str, log: Path) -> Path:
    """``path``; :class:`OpenSimToolError` (one line, naming the log) if ``tool`` did not
    write it."""
    if not path.is_file():
        raise OpenSimToolError(
            f"{tool} wrote no {path}: {last_log_line(log)} (OpenSim log: {log})"
        )
    return path
