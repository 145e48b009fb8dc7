"""DM.osim's leg as one mechanism: muscles, ligaments and both implant contacts, linearised.

In a gait frame every coordinate of the model is given (inverse kinematics) except the
*secondary* ones of the implant knee: the five tibiofemoral (``knee_add_r`` … ``knee_tz_r``)
and the six patellofemoral (``pf_flex_r`` … ``pf_tz_r``) coordinates. This module evaluates,
at one pose, what the coupled knee-and-muscle solve (:mod:`kneetribo.solvers.muscle_knee`)
needs on the *equation* coordinates ``E = primary + secondary``:

- the generalized forces of the 149 ligaments and of the two elastic-foundation contacts
  (tibiofemoral: insert on the femoral component; patellofemoral: patellar button on the
  femoral component), ``tau_passive`` [N or N m];
- their derivative with respect to the secondary coordinates, ``K = d tau_passive / d q_s``;
- the muscles' generalized force per newton of tension, ``-dl_i/dq_k`` (moment arms on the
  rotations, direction cosines on the translations), for every equation coordinate — the
  quadriceps act on the patellofemoral coordinates only (they insert on the patella), the
  hamstrings and gastrocnemii on the tibiofemoral ones as well;
- each muscle's force at full activation and its passive force at the frame's state
  (rigid tendon, force-length-velocity: OpenSim's
  ``Muscle.calcInextensibleTendonActiveFiberForce`` as OpenSim's static optimisation uses).

All derivatives are central differences of OpenSim's own path lengths (wrapping included) and
frame transforms, at ``2 |E| + 1`` poses: no wrapping or kinematics is re-implemented here.
The contact pressures are our elastic foundation (:mod:`kneetribo.physics.elastic_foundation`)
on DM's meshes, with OpenSim-JAM's lumped layer (E = 46.3 MPa, nu = 0.46, 5 + 5 mm).

References
----------
Smith CR, Vignos MF, Lenhart RL, Kaiser J, Thelen DG (2016). The influence of component
alignment and ligament properties on tibiofemoral contact forces in total knee replacement.
*J Biomech Eng* 138:021017 (DM.osim's ligaments and contact).
Lenhart RL, Kaiser J, Smith CR, Thelen DG (2015). Prediction and validation of
load-dependent behavior of the tibiofemoral and patellofemoral joints during movement.
*Ann Biomed Eng* 43:2675-2685 (COMAK).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneetribo.msk.knee.equilibrium import (
    DM_FEMUR_MESH,
    DM_INSERT_MESH,
    PATELLOFEMORAL_SECONDARY,
    ROTATIONAL_COORDINATES,
    TIBIOFEMORAL_SECONDARY,
    ContactPair,
    dm_contact_pair,
)
from kneetribo.msk.knee.generalized_forces import (
    EquilibriumError,
    relative_pose,
    twist_central_difference,
    wrench_generalized_forces,
)
from kneetribo.physics.elastic_foundation import (
    contact_jacobian,
    contact_loads,
    contact_pressures,
)
from kneetribo.physics.ligament import blankevoort_force_N, blankevoort_stiffness_N_per_m

#: DM's patellar button (the casting mesh of DM.osim's ``pf_contact``; metres, patella_implant).
DM_PATELLA_MESH = "patellar_button_contact.stl"
#: DM's implant meshes the solve reads (the data root's ``grand-challenge-dm/implant/``).
DM_IMPLANT_MESHES = (DM_INSERT_MESH, DM_FEMUR_MESH, DM_PATELLA_MESH)
#: The eleven secondary coordinates of DM's right knee.
DM_SECONDARY = TIBIOFEMORAL_SECONDARY + PATELLOFEMORAL_SECONDARY
#: Primary coordinates whose equations the muscles satisfy (COMAK's choice for DM:
#: jam-resources ``exampleWalkingTKA.m``); the other coordinates are prescribed.
DM_PRIMARY = ("hip_flex_r", "hip_add_r", "hip_rot_r", "knee_flex_r", "ankle_flex_r")
#: Central-difference steps [rad] and [m] (as the tibiofemoral equilibrium uses).
FD_ROTATION_RAD = 1e-4
FD_TRANSLATION_M = 1e-5
#: Ray depth of the contact search [m]: deeper than any step of the solve.
CONTACT_MAX_DEPTH_M = 0.003
#: Specific tension for muscle volumes V = l_opt F_max / sigma [Pa] (COMAKTarget.cpp's 350 kPa).
SPECIFIC_TENSION_PA = 350e3


@dataclass(frozen=True)
class MuscleState:
    """Muscle properties of one frame (rigid tendon).

    Attributes
    ----------
    names : tuple of str
    active_capacity_N : numpy.ndarray
        Tendon force at full activation minus the passive part [N] (>= 0).
    passive_force_N : numpy.ndarray
        Tendon force at zero activation [N].
    volume_m3 : numpy.ndarray
        ``l_opt F_max / 350 kPa`` [m³] (the volume weights of COMAK and AnyBody).
    """

    names: tuple[str, ...]
    active_capacity_N: np.ndarray
    passive_force_N: np.ndarray
    volume_m3: np.ndarray


@dataclass(frozen=True)
class Linearization:
    """Generalized forces of the passive structures and the muscle levers at one pose.

    Rows are the equation coordinates ``coordinates`` (primary first, then secondary);
    columns of ``stiffness`` the secondary ones.

    Attributes
    ----------
    coordinates : tuple of str
    n_primary : int
    q_secondary : numpy.ndarray
        The secondary coordinates of this pose [rad, m].
    passive_gf : numpy.ndarray
        Ligaments + contacts [N, N m].
    ligament_gf, contact_gf : numpy.ndarray
        The two parts of ``passive_gf``; ``contact_gf`` per pair in ``pair_gf``.
    stiffness : numpy.ndarray, shape (|E|, |S|)
        ``d passive_gf / d q_s`` (Gauss-Newton ligament term plus the diagonal path curvature,
        the contacts' exact foundation derivative; the twists' own variation is left out).
    muscle_gf_per_N : numpy.ndarray, shape (|E|, n_muscles)
        ``-dl_i/dq_k`` [m or 1].
    ligament_force_N : numpy.ndarray
    contact : dict
        Per pair name, the contact loads (``medial``, ``lateral``, ``total`` for the
        tibiofemoral pair) on the pair's target, in its frame.
    pair_gf : dict
        Per pair name, its generalized forces [N, N m].
    pair_pose : dict
        Per pair name, the pose ``(R, p)`` of its target frame in its casting frame
        (``x_casting = R x_target + p``; the insert in the femoral component's frame).
    """

    coordinates: tuple[str, ...]
    n_primary: int
    q_secondary: np.ndarray
    passive_gf: np.ndarray
    ligament_gf: np.ndarray
    contact_gf: np.ndarray
    stiffness: np.ndarray
    muscle_gf_per_N: np.ndarray
    ligament_force_N: np.ndarray
    contact: dict
    pair_gf: dict
    pair_pose: dict


def _transform(frame, state):
    t = frame.getTransformInGround(state)
    rot = t.R()
    return (np.array([[rot.get(a, b) for b in range(3)] for a in range(3)]),
            t.p().to_numpy())


class ImplantKnee:
    """DM.osim (or a model like it) with its muscles, ligaments and two contact pairs.

    Parameters
    ----------
    model_path : path-like
        A copy of the model OpenSim 4.6 loads with its ligaments
        (:func:`kneetribo.msk.knee.model.write_stripped_model`, ``keep_ligaments=True``).
    definition : kneetribo.msk.knee.osim_reader.OsimModelDefinition
    pairs : sequence of ContactPair
        The contacts (the first is the tibiofemoral one, whose loads are split into
        compartments).
    primary, secondary : sequence of str
        Equation coordinates solved by muscles (primary) and by the secondary equilibrium.
    muscles : sequence of str, optional
        Muscles of the solve (default: every muscle of the model).
    """

    def __init__(self, model_path, definition, pairs: Sequence[ContactPair], *,
                 primary: Sequence[str] = DM_PRIMARY, secondary: Sequence[str] = DM_SECONDARY,
                 muscles: Sequence[str] | None = None):
        import opensim as osim

        osim.Logger.setLevelString("error")  # the missing display meshes warn ~200 times
        self._osim = osim
        self.definition = definition
        self.model = osim.Model(str(model_path))
        self.state = self.model.initSystem()
        coord_set = self.model.getCoordinateSet()
        self._coords = {c.getName(): c for c in
                        (coord_set.get(i) for i in range(coord_set.getSize()))}
        self.primary = tuple(primary)
        self.secondary = tuple(secondary)
        self.coordinates = self.primary + self.secondary
        missing = [c for c in self.coordinates if c not in self._coords]
        if missing:
            raise EquilibriumError(f"coordinates {missing} are not in {model_path}")
        self.rotational = np.array([c in ROTATIONAL_COORDINATES or
                                    self._coords[c].getMotionType() == 1
                                    for c in self.coordinates])
        self.steps = np.where(self.rotational, FD_ROTATION_RAD, FD_TRANSLATION_M)
        self.defaults = {c.name: c.default_value for c in definition.coordinates}
        bundles = {b.name: b for b in definition.ligaments}
        forces = self.model.getForceSet()
        self.ligament_names = tuple(bundles)
        self._lig_paths = [osim.GeometryPath.safeDownCast(
            osim.Blankevoort1991Ligament.safeDownCast(forces.get(n)).get_path())
            for n in self.ligament_names]
        b = [bundles[n] for n in self.ligament_names]
        self.slack_length_m = np.array([x.slack_length_m for x in b])
        self.linear_stiffness_N = np.array([x.linear_stiffness_N for x in b])
        self.transition_strain = np.array([x.transition_strain for x in b])
        muscle_set = self.model.getMuscles()
        all_muscles = [muscle_set.get(i) for i in range(muscle_set.getSize())]
        names = [m.getName() for m in all_muscles] if muscles is None else list(muscles)
        by_name = {m.getName(): m for m in all_muscles}
        unknown = [n for n in names if n not in by_name]
        if unknown:
            raise EquilibriumError(f"muscles {unknown} are not in {model_path}")
        self.muscle_names = tuple(names)
        self._muscles = [by_name[n] for n in names]
        self._muscle_paths = [m.getGeometryPath() for m in self._muscles]
        self.volume_m3 = np.array([m.getOptimalFiberLength() * m.getMaxIsometricForce()
                                   for m in self._muscles]) / SPECIFIC_TENSION_PA
        self._lig_depends = self._path_dependence(self._lig_paths)
        self._mus_depends = self._path_dependence(self._muscle_paths)
        self.pairs = tuple(pairs)
        self._frames = [(self._frame(p.casting_frame), self._frame(p.target_frame))
                        for p in self.pairs]
        self._previous = [None] * len(self.pairs)
        #: Work counters of :meth:`linearize` (calls, OpenSim poses, seconds in the OpenSim
        #: poses and in the contact evaluations), for the benchmarks.
        self.work = {"linearizations": 0, "poses": 0, "opensim_s": 0.0, "contact_s": 0.0}
        self.set_pose({})

    def _moved_bodies(self, coordinate: str, children: Mapping[str, list[str]]) -> set[str]:
        """Bodies that move when ``coordinate`` changes: its joint's child and everything
        below it in the tree (``children``: body → child bodies)."""
        start = self._coords[coordinate].getJoint().getChildFrame().findBaseFrame().getName()
        moved, todo = set(), [start]
        while todo:
            b = todo.pop()
            if b not in moved:
                moved.add(b)
                todo.extend(children.get(b, []))
        return moved

    def _path_dependence(self, paths) -> np.ndarray:
        """``(n_coordinates, n_paths)``: whether a coordinate can change a path's length.

        A path whose points and wrap surfaces all lie on bodies the coordinate moves, or all
        on bodies it does not, keeps its length exactly; its central differences are zero and
        are not evaluated. A path with a point of another kind than a fixed ``PathPoint``
        (moving or conditional points depend on coordinates themselves) counts as dependent
        on every coordinate.
        """
        bodies = []
        for path in paths:
            points = path.getPathPointSet()
            b = set()
            plain = True
            for j in range(points.getSize()):
                point = points.get(j)
                plain &= point.getConcreteClassName() == "PathPoint"
                b.add(point.getParentFrame().findBaseFrame().getName())
            wraps = path.getWrapSet()
            for j in range(wraps.getSize()):
                b.add(wraps.get(j).getWrapObject().getFrame().findBaseFrame().getName())
            bodies.append(b if plain else None)
        joints = self.model.getJointSet()
        children: dict[str, list[str]] = {}
        for i in range(joints.getSize()):
            j = joints.get(i)
            children.setdefault(j.getParentFrame().findBaseFrame().getName(), []).append(
                j.getChildFrame().findBaseFrame().getName())
        out = np.ones((len(self.coordinates), len(paths)), dtype=bool)
        for k, name in enumerate(self.coordinates):
            moved = self._moved_bodies(name, children)
            for i, b in enumerate(bodies):
                if b is not None:
                    inside = len(b & moved)
                    out[k, i] = 0 < inside < len(b)
        return out

    def _frame(self, path):
        return self._osim.Frame.safeDownCast(self.model.getComponent(path))

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_dm(cls, data_dir, workdir, *, model=None, dm_path=None, **kwargs) -> ImplantKnee:
        """DM's leg: DM.osim with its 149 ligaments, the tibiofemoral pair (insert on
        ``tibia_implant``, femoral component on ``femur_implant``) and the patellofemoral
        pair (``patellar_button_contact.stl`` on ``patella_implant``, femoral component),
        both with OpenSim-JAM's lumped layer of the two meshes' properties.

        ``model`` is an already written loadable copy (default: one is written into
        ``workdir``); ``dm_path`` the model file read (default DM.osim of ``data_dir``).
        """
        from kneetribo.io.contact_mesh import read_contact_mesh
        from kneetribo.msk.knee.model import read_osim_model, write_stripped_model

        data_dir = Path(data_dir)
        dm_path = Path(dm_path or data_dir / "grand-challenge-dm" / "model" / "DM.osim")
        implant = data_dir / "grand-challenge-dm" / "implant"
        dm = read_osim_model(dm_path)
        model_path = model or write_stripped_model(dm_path, workdir, keep_ligaments=True)
        femur = read_contact_mesh(implant / DM_FEMUR_MESH)
        pairs = [dm_contact_pair(dm, implant, "knee_contact", "tibia_implant", DM_INSERT_MESH,
                                 femur=femur),
                 dm_contact_pair(dm, implant, "pf_contact", "patella_implant", DM_PATELLA_MESH,
                                 femur=femur)]
        return cls(model_path, dm, pairs, **kwargs)

    # ---------------------------------------------------------------- poses
    def set_pose(self, values: Mapping[str, float], speeds: Mapping[str, float] | None = None):
        """Every coordinate at ``values`` (rad, m; default value where absent), speeds at
        ``speeds`` (rad/s, m/s; 0 where absent)."""
        unknown = set(values) - set(self._coords)
        if unknown:
            raise KeyError(f"unknown coordinates {sorted(unknown)}")
        speeds = speeds or {}
        for name, coord in self._coords.items():
            coord.setValue(self.state, float(values.get(name, self.defaults.get(name, 0.0))),
                           False)
            coord.setSpeedValue(self.state, float(speeds.get(name, 0.0)))
        self.model.realizePosition(self.state)

    @property
    def translational_coordinates(self) -> frozenset[str]:
        """Names of the model's translational coordinates (in m; the others in rad)."""
        return frozenset(n for n, c in self._coords.items() if c.getMotionType() == 2)

    def frame_offset(self, frame: str, in_frame: str):
        """Pose ``(R, p)`` of OpenSim frame ``frame`` in ``in_frame`` at the current pose."""
        ra, pa = _transform(self._frame(in_frame), self.state)
        rb, pb = _transform(self._frame(frame), self.state)
        return ra.T @ rb, ra.T @ (pb - pa)

    def secondary_values(self) -> np.ndarray:
        return np.array([self._coords[c].getValue(self.state) for c in self.secondary])

    def set_secondary(self, q) -> None:
        for name, value in zip(self.secondary, q, strict=True):
            self._coords[name].setValue(self.state, float(value), False)
        self.model.realizePosition(self.state)

    def muscle_state(self) -> MuscleState:
        """Capacities and passive forces at the current pose and speeds (rigid tendon)."""
        self.model.realizeVelocity(self.state)
        full = np.array([m.calcInextensibleTendonActiveFiberForce(self.state, 1.0)
                         for m in self._muscles])
        passive = np.array([self._passive_force(m) for m in self._muscles])
        return MuscleState(self.muscle_names, np.clip(full, 0.0, None), passive,
                           self.volume_m3)

    def _passive_force(self, muscle) -> float:
        """Passive fibre force along the tendon, rigid tendon, constant-height pennation."""
        osim = self._osim
        millard = osim.Millard2012EquilibriumMuscle.safeDownCast(muscle)
        if millard is None:
            return 0.0
        l_opt = millard.getOptimalFiberLength()
        height = l_opt * np.sin(millard.getPennationAngleAtOptimalFiberLength())
        along = millard.getLength(self.state) - millard.getTendonSlackLength()
        if along <= 0:
            return 0.0
        fibre = np.hypot(along, height)
        value = millard.getFiberForceLengthCurve().calcValue(fibre / l_opt)
        return float(value * millard.getMaxIsometricForce() * along / fibre)

    def _pose_data(self, k: int | None = None, base=None):
        """Path lengths and pair poses at the current pose; for a pose perturbed in
        coordinate ``k``, the paths it cannot change keep their ``base`` lengths."""
        s = self.state
        if k is None:
            lig = np.array([p.getLength(s) for p in self._lig_paths])
            mus = np.array([p.getLength(s) for p in self._muscle_paths])
        else:
            lig, mus = base[0].copy(), base[1].copy()
            for i in np.flatnonzero(self._lig_depends[k]):
                lig[i] = self._lig_paths[i].getLength(s)
            for i in np.flatnonzero(self._mus_depends[k]):
                mus[i] = self._muscle_paths[i].getLength(s)
        poses = [relative_pose(*_transform(c, s), *_transform(t, s)) for c, t in self._frames]
        return lig, mus, poses

    # ---------------------------------------------------------------- linearization
    def linearize(self, q_secondary=None) -> Linearization:
        """Generalized forces and their derivatives at the current pose, with the secondary
        coordinates at ``q_secondary`` (default: as they are)."""
        if q_secondary is not None:
            self.set_secondary(q_secondary)
        n = len(self.coordinates)
        ns = len(self.secondary)
        t0 = time.perf_counter()
        base = [self._coords[c].getValue(self.state) for c in self.coordinates]
        lig0, mus0, poses0 = self._pose_data()
        a_lig = np.empty((n, len(lig0)))
        curv = np.zeros((n, len(lig0)))
        a_mus = np.empty((n, len(mus0)))
        twists = [np.empty((n, 6)) for _ in self.pairs]
        for k, name in enumerate(self.coordinates):
            coord, h = self._coords[name], self.steps[k]
            data = []
            for sign in (1.0, -1.0):
                coord.setValue(self.state, base[k] + sign * h, False)
                self.model.realizePosition(self.state)
                data.append(self._pose_data(k, (lig0, mus0)))
            coord.setValue(self.state, base[k], False)
            (lp, mp, pp), (lm, mm, pm) = data
            a_lig[k] = (lp - lm) / (2 * h)
            curv[k] = (lp - 2 * lig0 + lm) / h**2
            a_mus[k] = (mp - mm) / (2 * h)
            for j in range(len(self.pairs)):
                twists[j][k] = twist_central_difference(pp[j], pm[j], poses0[j], h)
        self.model.realizePosition(self.state)
        t1 = time.perf_counter()
        force = blankevoort_force_N(lig0, self.slack_length_m, self.linear_stiffness_N,
                                    self.transition_strain)
        dfdl = blankevoort_stiffness_N_per_m(lig0, self.slack_length_m,
                                             self.linear_stiffness_N, self.transition_strain)
        tau_lig = -a_lig @ force
        sec = slice(n - ns, n)
        stiff = -(a_lig * dfdl) @ a_lig[sec].T
        stiff[sec, :] -= np.diag(curv[sec] @ force)
        tau_c = np.zeros(n)
        contact, pair_gf = {}, {}
        for j, pair in enumerate(self.pairs):
            r_m, p_m = poses0[j]
            fp = contact_pressures(pair.target, pair.casting, r_m.T, -r_m.T @ p_m,
                                   max_depth_m=CONTACT_MAX_DEPTH_M, previous=self._previous[j])
            self._previous[j] = fp
            loads = contact_loads(pair.target, fp, pair.compartments)
            total = loads["total"]
            gf = wrench_generalized_forces(total.force_N, total.moment_Nm, twists[j])
            tau_c += gf
            pair_gf[pair.name] = gf
            contact[pair.name] = loads
            jac6 = contact_jacobian(pair.target, fp)
            g = twists[j]
            stiff += -g @ jac6 @ g[sec].T if g.size else 0.0
        w = self.work
        w["linearizations"] += 1
        w["poses"] += 2 * n + 1
        w["opensim_s"] += t1 - t0
        w["contact_s"] += time.perf_counter() - t1
        return Linearization(
            coordinates=self.coordinates, n_primary=n - ns,
            q_secondary=np.array(base[n - ns:]), passive_gf=tau_lig + tau_c,
            ligament_gf=tau_lig, contact_gf=tau_c, stiffness=stiff,
            muscle_gf_per_N=-a_mus, ligament_force_N=force, contact=contact,
            pair_gf=pair_gf, pair_pose={p.name: poses0[j] for j, p in enumerate(self.pairs)})


__all__ = ["DM_IMPLANT_MESHES", "DM_PATELLA_MESH", "DM_PRIMARY", "DM_SECONDARY", "ImplantKnee",
           "Linearization", "MuscleState"]
