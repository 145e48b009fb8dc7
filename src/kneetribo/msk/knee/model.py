"""The knee of an OpenSim-JAM model (DM.osim): XML reader, loadable copy, ligament paths.

Three layers:

1. :func:`read_osim_model` reads the model XML with ElementTree (no OpenSim needed): bodies,
   joints with their coordinates and SpatialTransform axes, muscles, the
   ``Blankevoort1991Ligament`` bundles with every parameter and path, the wrap objects, and
   the ``Smith2018ContactMesh`` / ``Smith2018ArticularContactForce`` elements, into immutable
   dataclasses. Missing required elements raise :class:`OsimModelError` naming the element.
2. :func:`write_stripped_model` writes a copy that plain OpenSim 4.6 loads: it removes the
   OpenSim-JAM contact classes (``Smith2018ArticularContactForce``, ``Smith2018ContactMesh``)
   and, unless ``keep_ligaments``, the ligaments. ``Blankevoort1991Ligament`` itself is an
   OpenSim-core class since 4.x and *does* load in OpenSim 4.6 (checked on DM.osim: 149
   ligaments, 52 coordinates, 44 muscles). :func:`load_stripped_model` loads a copy and
   reports its coordinates.
3. :class:`LigamentPathEvaluator` puts the model in a knee pose and evaluates every bundle:
   the path points in ground (``PhysicalFrame.findStationLocationInGround``), the straight
   polyline length through them, the wrapped path length computed by OpenSim's own
   ``GeometryPath`` (the same code the JAM plugin uses, with the model's WrapEllipsoid /
   WrapCylinder objects and the ``hybrid`` method), the strain and force from
   :mod:`kneetribo.physics.ligament`, and the resultant force and moment on the tibia.

OpenSim is imported only inside the functions that need it.

References
----------
Smith, C. R., Vignos, M. F., Lenhart, R. L., Kaiser, J., Thelen, D. G. (2016). The influence
of component alignment and ligament properties on tibiofemoral contact forces in total knee
replacement. *J. Biomech. Eng.* 138(2), 021017.
Lenhart, R. L., Kaiser, J., Smith, C. R., Thelen, D. G. (2015). Prediction and validation of
load-dependent behavior of the tibiofemoral and patellofemoral joints during movement.
*Ann. Biomed. Eng.* 43(11), 2675–2685.
Seth, A. et al. (2018). OpenSim: simulating musculoskeletal dynamics and neuromuscular
control to study human and animal movement. *PLoS Comput. Biol.* 14(7), e1006223.

The definitions live in :mod:`kneetribo.msk.knee.osim_model`, the XML reader in
:mod:`kneetribo.msk.knee.osim_reader`; this module re-exports :func:`read_osim_model` and
:class:`OsimModelError` for callers of the three layers.
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneetribo.msk.knee.generalized_forces import path_wrench_on_bodies
from kneetribo.msk.knee.osim_model import (
    JAM_CONTACT_CLASSES,
    LIGAMENT_CLASS,
    TIBIOFEMORAL_JOINT,
    OsimModelDefinition,
    OsimModelError,
)
from kneetribo.msk.knee.osim_reader import read_osim_model
from kneetribo.physics.ligament import (
    blankevoort_force_N,
    ligament_strain,
)

# --------------------------------------------------------------------------------------------
# loadable copy
# --------------------------------------------------------------------------------------------


def current_path_points(geometry_path, state) -> tuple[np.ndarray, list[str]]:
    """Current points of an OpenSim ``GeometryPath`` (wrap points included): ground
    positions ``(n, 3)`` [m] and the base body of each."""
    current = geometry_path.getCurrentPath(state)
    pts, bodies = [], []
    for k in range(current.getSize()):
        p = current.get(k)
        pts.append(p.getLocationInGround(state).to_numpy())
        bodies.append(p.getParentFrame().findBaseFrame().getName())
    return np.array(pts), bodies


@dataclass(frozen=True)
class StrippedModelInfo:
    """What OpenSim reports for a loaded copy: coordinate names, counts."""

    path: Path
    coordinate_names: tuple[str, ...]
    n_muscles: int
    n_ligaments: int
    n_forces: int
    load_time_s: float


def write_stripped_model(source: str | Path, folder: str | Path, *,
                         keep_ligaments: bool = False, name: str | None = None) -> Path:
    """Write a copy of an OpenSim-JAM model that plain OpenSim 4.6 loads.

    Removes every ``Smith2018ArticularContactForce`` and ``Smith2018ContactMesh`` element and,
    unless ``keep_ligaments``, every ``Blankevoort1991Ligament``. The ligaments are kept for
    :class:`LigamentPathEvaluator` (OpenSim 4.6 has the class; it gives the wrapped paths). Mesh
    files referenced by ``Mesh`` geometry are not copied (OpenSim warns and goes on).

    Parameters
    ----------
    source : str or pathlib.Path
        The original model (read only).
    folder : str or pathlib.Path
        Output folder, created if needed; must not be the source's folder or inside it.
    keep_ligaments : bool, optional
        Keep the 149 ``Blankevoort1991Ligament`` bundles (default False).
    name : str, optional
        File name; default ``<stem>_stripped.osim`` or ``<stem>_ligaments.osim``.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    source = Path(source).resolve()
    folder = Path(folder).resolve()
    if folder == source.parent or source.parent in folder.parents:
        raise ValueError(
            f"refusing to write into the model's own folder {source.parent} (read-only data); "
            "give another folder")
    tree = ET.parse(source)
    remove = set(JAM_CONTACT_CLASSES) | (set() if keep_ligaments else {LIGAMENT_CLASS})
    for parent in tree.getroot().iter():
        for child in list(parent):
            if child.tag in remove:
                parent.remove(child)
    suffix = "ligaments" if keep_ligaments else "stripped"
    out = folder / (name or f"{source.stem}_{suffix}.osim")
    folder.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".osim.tmp")
    tree.write(tmp, encoding="UTF-8", xml_declaration=True)
    tmp.replace(out)
    return out


def _load_opensim_model(path: Path):
    import opensim as osim

    model = osim.Model(str(path))
    state = model.initSystem()
    return model, state


def load_stripped_model(path: str | Path) -> StrippedModelInfo:
    """Load a copy written by :func:`write_stripped_model` in OpenSim and report its contents."""
    path = Path(path)
    t0 = time.perf_counter()
    model, _ = _load_opensim_model(path)
    elapsed = time.perf_counter() - t0
    coords = model.getCoordinateSet()
    forces = model.getForceSet()
    n_lig = sum(1 for i in range(forces.getSize())
                if forces.get(i).getConcreteClassName() == LIGAMENT_CLASS)
    return StrippedModelInfo(
        path=path,
        coordinate_names=tuple(coords.get(i).getName() for i in range(coords.getSize())),
        n_muscles=model.getMuscles().getSize(),
        n_ligaments=n_lig,
        n_forces=forces.getSize(),
        load_time_s=elapsed,
    )


# --------------------------------------------------------------------------------------------
# ligament paths in a knee pose
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LigamentPose:
    """Every bundle evaluated in one pose (arrays over bundles, in ``names`` order).

    Attributes
    ----------
    names : tuple of str
    coordinates : dict
        Values of the tibiofemoral coordinates in this pose (rad, m).
    polyline_length_m : numpy.ndarray
        Straight lines through the path points (no wrapping) [m].
    path_length_m : numpy.ndarray or None
        OpenSim GeometryPath length with wrapping [m]; None without the model's ligaments.
    slack_length_m, strain, force_N : numpy.ndarray
        Slack length, strain and Blankevoort force on ``path_length_m`` (or the polyline
        length when ``path_length_m`` is None).
    tibia_force_N, tibia_moment_Nm : numpy.ndarray
        Resultant (3,) of the ligament forces on the tibia, expressed in the tibia frame;
        moment about the origin of the tibia's knee-joint frame.
    points_ground_m : tuple of numpy.ndarray
        Per bundle, the path points (``n_points`` x 3) in ground [m].
    """

    names: tuple[str, ...]
    coordinates: dict
    polyline_length_m: np.ndarray
    path_length_m: np.ndarray | None
    slack_length_m: np.ndarray
    strain: np.ndarray
    force_N: np.ndarray
    tibia_force_N: np.ndarray
    tibia_moment_Nm: np.ndarray
    points_ground_m: tuple[np.ndarray, ...]

    @property
    def wrapping_effect_m(self) -> np.ndarray | None:
        """``path_length_m - polyline_length_m`` [m] (0 for bundles that do not wrap)."""
        if self.path_length_m is None:
            return None
        return self.path_length_m - self.polyline_length_m


@dataclass(frozen=True)
class FlexionSweep:
    """Bundle strains and forces over a passive flexion sweep (rows = poses)."""

    names: tuple[str, ...]
    groups: tuple[str, ...]
    flexion_rad: np.ndarray
    strain: np.ndarray
    force_N: np.ndarray
    polyline_strain: np.ndarray
    tibia_force_N: np.ndarray
    tibia_moment_Nm: np.ndarray
    ms_per_pose: float


class LigamentPathEvaluator:
    """Ligament paths of an OpenSim model put in tibiofemoral poses.

    Parameters
    ----------
    model_path : str or pathlib.Path
        A loadable model (:func:`write_stripped_model`). With ``keep_ligaments=True`` its
        ``Blankevoort1991Ligament`` paths give the wrapped lengths; without, only polyline
        lengths through the path points are computed.
    definition : OsimModelDefinition
        The original model's definition (ligament parameters and path points).
    tibia_body : str, optional
        Body whose ligament resultant is reported (default ``tibia_r``).
    knee_joint : str, optional
        Tibiofemoral joint (default ``knee_r``); its child frame is the moment reference.
    """

    def __init__(self, model_path: str | Path, definition: OsimModelDefinition, *,
                 tibia_body: str = "tibia_r", knee_joint: str = TIBIOFEMORAL_JOINT):
        import opensim as osim

        self._osim = osim
        self.definition = definition
        self.model, self.state = _load_opensim_model(Path(model_path))
        self.bundles = definition.ligaments
        self.names = tuple(b.name for b in self.bundles)
        self.tibia_body = tibia_body
        joint = definition.joint(knee_joint)
        self.knee_coordinates = joint.coordinate_names
        coord_set = self.model.getCoordinateSet()
        self._coords = {c.getName(): c for c in
                        (coord_set.get(i) for i in range(coord_set.getSize()))}
        missing = [c for c in self.knee_coordinates if c not in self._coords]
        if missing:
            raise OsimModelError(f"{model_path}: coordinates {missing} not in the model")
        self._defaults = {c.name: c.default_value for c in definition.coordinates}
        self._ground = self.model.getGround()
        self._frames = {}
        for b in self.bundles:
            for p in b.path_points:
                if p.frame not in self._frames:
                    self._frames[p.frame] = osim.PhysicalFrame.safeDownCast(
                        self.model.getComponent(p.frame))
        self._locations = [[osim.Vec3(*p.location_m) for p in b.path_points]
                           for b in self.bundles]
        self._tibia = osim.PhysicalFrame.safeDownCast(
            self.model.getComponent(f"/bodyset/{tibia_body}"))
        self._knee_child = osim.PhysicalFrame.safeDownCast(
            self.model.getJointSet().get(knee_joint).getChildFrame())
        forces = self.model.getForceSet()
        self._paths = None
        if all(forces.contains(n) for n in self.names):
            self._paths = [osim.GeometryPath.safeDownCast(
                osim.Blankevoort1991Ligament.safeDownCast(forces.get(n)).get_path())
                for n in self.names]
        self.slack_length_m = np.array([b.slack_length_m for b in self.bundles])
        self.linear_stiffness_N = np.array([b.linear_stiffness_N for b in self.bundles])
        self.transition_strain = np.array([b.transition_strain for b in self.bundles])

    @property
    def has_wrapped_paths(self) -> bool:
        return self._paths is not None

    def set_pose(self, coordinates: Mapping[str, float] | None = None) -> None:
        """All coordinates at their defaults, then the given ones (rad, m); realise positions."""
        values = dict(self._defaults)
        if coordinates:
            unknown = set(coordinates) - set(self._coords)
            if unknown:
                raise KeyError(f"unknown coordinates {sorted(unknown)}")
            values.update(coordinates)
        for name, coord in self._coords.items():
            coord.setValue(self.state, float(values.get(name, 0.0)), False)
        self.model.realizePosition(self.state)

    def rotation_in_ground(self, frame: str) -> np.ndarray:
        """3x3 rotation of a frame (component path, e.g. ``/bodyset/tibia_r``) in ground, in the
        current pose (columns: the frame's axes in ground)."""
        f = self._osim.Frame.safeDownCast(self.model.getComponent(frame))
        rot = f.getTransformInGround(self.state).R()
        return np.array([[rot.get(a, b) for b in range(3)] for a in range(3)])

    def path_lengths_m(self, coordinates: Mapping[str, float] | None = None) -> np.ndarray:
        """Bundle lengths in a pose, the cheap call for solvers [m].

        OpenSim's wrapped GeometryPath lengths when the model has the ligaments, else the
        polyline lengths through the path points.
        """
        self.set_pose(coordinates)
        s = self.state
        if self._paths is not None:
            return np.array([p.getLength(s) for p in self._paths])
        return self._polyline()[1]

    def _polyline(self):
        """Path points in ground (per bundle, n x 3) and polyline lengths in the current state."""
        s = self.state
        points = []
        lengths = np.empty(len(self.bundles))
        for i, (b, locs) in enumerate(zip(self.bundles, self._locations, strict=True)):
            xyz = np.array([self._frames[p.frame].findStationLocationInGround(s, loc).to_numpy()
                            for p, loc in zip(b.path_points, locs, strict=True)])
            points.append(xyz)
            lengths[i] = np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()
        return points, lengths

    def _path_points_and_bodies(self, i: int):
        """Current path of bundle ``i`` (wrap points included): ground positions and bodies."""
        if self._paths is None:
            return None
        return current_path_points(self._paths[i], self.state)

    def evaluate(self, coordinates: Mapping[str, float] | None = None) -> LigamentPose:
        """Evaluate every bundle in a pose (see :class:`LigamentPose`).

        Parameters
        ----------
        coordinates : mapping, optional
            Coordinate values (e.g. the six of ``knee_r``); others stay at the defaults.
        """
        self.set_pose(coordinates)
        s = self.state
        points, poly = self._polyline()
        wrapped = None
        if self._paths is not None:
            wrapped = np.array([p.getLength(s) for p in self._paths])
        length = wrapped if wrapped is not None else poly
        strain = ligament_strain(length, self.slack_length_m)
        force = blankevoort_force_N(length, self.slack_length_m, self.linear_stiffness_N,
                                    self.transition_strain)
        f_tib, m_tib = self._tibia_resultant(force, points)
        return LigamentPose(
            names=self.names,
            coordinates={n: float(self._coords[n].getValue(s)) for n in self.knee_coordinates},
            polyline_length_m=poly, path_length_m=wrapped,
            slack_length_m=self.slack_length_m, strain=strain, force_N=force,
            tibia_force_N=f_tib, tibia_moment_Nm=m_tib, points_ground_m=tuple(points),
        )

    def _tibia_resultant(self, force, polyline_points):
        """Force and moment of the bundles on the tibia, in the tibia frame.

        As OpenSim's ``GeometryPath::addInEquivalentForces``: where consecutive points of the
        current path lie on different bodies, the tension pulls each point toward the other;
        wrap points on the tibia's own wrap surfaces belong to the tibia.
        """
        s = self.state
        origin = self._knee_child.getPositionInGround(s).to_numpy()
        total_f = np.zeros(3)
        total_m = np.zeros(3)
        for i, f in enumerate(force):
            if f <= 0:
                continue
            current = self._path_points_and_bodies(i)
            if current is None:
                pts, bodies = polyline_points[i], list(self.bundles[i].bodies)
            else:
                pts, bodies = current
            df, dm = path_wrench_on_bodies(pts, bodies, f, {self.tibia_body}, origin)
            total_f += df
            total_m += dm
        rot = self._tibia.getTransformInGround(s).R()
        r = np.array([[rot.get(a, b) for b in range(3)] for a in range(3)])
        return r.T @ total_f, r.T @ total_m

    def flexion_sweep(self, flexion_rad: Sequence[float],
                      flexion_coordinate: str | None = None,
                      others: Mapping[str, float] | None = None) -> FlexionSweep:
        """Passive sweep of the primary flexion; other coordinates at default (or ``others``).

        Parameters
        ----------
        flexion_rad : sequence of float
            Flexion angles [rad].
        flexion_coordinate : str, optional
            Default: the knee joint's first coordinate (``knee_flex_r``).
        others : mapping, optional
            Fixed values of other coordinates (rad, m).
        """
        name = flexion_coordinate or self.knee_coordinates[0]
        flex = np.asarray(flexion_rad, dtype=float)
        n, m = flex.size, len(self.bundles)
        strain, force, pstrain = np.empty((n, m)), np.empty((n, m)), np.empty((n, m))
        f_t, m_t = np.empty((n, 3)), np.empty((n, 3))
        t0 = time.perf_counter()
        for i, q in enumerate(flex):
            pose = self.evaluate({**(others or {}), name: float(q)})
            strain[i], force[i] = pose.strain, pose.force_N
            pstrain[i] = ligament_strain(pose.polyline_length_m, self.slack_length_m)
            f_t[i], m_t[i] = pose.tibia_force_N, pose.tibia_moment_Nm
        ms = (time.perf_counter() - t0) / max(n, 1) * 1e3
        return FlexionSweep(
            names=self.names, groups=tuple(b.group for b in self.bundles), flexion_rad=flex,
            strain=strain, force_N=force, polyline_strain=pstrain, tibia_force_N=f_t,
            tibia_moment_Nm=m_t, ms_per_pose=ms,
        )

    def opensim_ligament_forces(self) -> np.ndarray:
        """``getTotalForce`` of the model's own ligaments in the current state [N] (a check)."""
        if self._paths is None:
            raise RuntimeError("the loaded model has no ligaments (keep_ligaments=False)")
        self.model.realizeVelocity(self.state)
        forces = self.model.getForceSet()
        return np.array([self._osim.Blankevoort1991Ligament.safeDownCast(forces.get(n))
                         .getTotalForce(self.state) for n in self.names])


__all__ = [
    "FlexionSweep",
    "LigamentPathEvaluator",
    "LigamentPose",
    "OsimModelError",
    "StrippedModelInfo",
    "load_stripped_model",
    "read_osim_model",
    "write_stripped_model",
]
