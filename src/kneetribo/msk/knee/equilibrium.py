"""Equilibrium of the secondary knee coordinates (the force-dependent knee, FDK, of stage 1).

For given primary coordinates (flexion and every other model coordinate that is not solved)
and given external generalized forces on the secondary coordinates, find the secondary
coordinates ``q_s`` where the generalized forces of the ligaments, the articular contact and
the given loads balance::

    R(q_s) = tau_lig(q_s) + tau_contact(q_s) + tau_spring(q_s) + tau_ext(q_s) = 0.

This module is the OpenSim side: DM's knee (:class:`KneeEquilibrium`: its ligament paths,
the implant contact pair placed by the OpenSim frame transforms, :class:`TibiaLoad`). The
generalized forces and their Jacobian are described and computed in
:mod:`kneetribo.msk.knee.generalized_forces`; the root is found by the generic
Levenberg-Marquardt solver of :mod:`kneetribo.solvers.equilibrium` (stop test in the units of
the tolerance: 1 N, 0.1 N m, and the Newton estimate of the remaining kinematic error below
50 µm and 0.1°; a frame that does not converge is reported with its reason, never silently);
sweeps along a primary coordinate are in :mod:`kneetribo.msk.knee.sweep`.

References
----------
Smith, C. R., Brandon, S. C. E., Thelen, D. G. (2019). Can altered neuromuscular coordination
restore soft tissue loading patterns in anterior cruciate ligament and menisci deficient
knees during walking? *J. Biomech.* 82, 124-133 (COMAK).
Lenhart, R. L., Kaiser, J., Smith, C. R., Thelen, D. G. (2015). Prediction and validation of
load-dependent behavior of the tibiofemoral and patellofemoral joints during movement.
*Ann. Biomed. Eng.* 43, 2675-2685.
Andersen, M. S., de Zee, M., Damsgaard, M., Nolte, D., Rasmussen, J. (2017). Introduction to
force-dependent kinematics: theory and application to mandible modeling. *J. Biomech. Eng.*
139, 091001.
Bei, Y., Fregly, B. J. (2004). Multibody dynamic simulation of knee contact mechanics.
*Med. Eng. Phys.* 26, 777-789.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kneetribo.msk.knee.generalized_forces import (
    EquilibriumError,
    Evaluation,
    contact_generalized_stiffness,
    external_generalized_forces,
    foundation_energy_J,
    length_derivatives,
    ligament_spring_stiffness,
    relative_pose,
    twist_central_difference,
    wrench_generalized_forces,
)
from kneetribo.physics.elastic_foundation import (
    ContactMesh,
    compartment_masks,
    contact_jacobian,
    contact_loads,
    contact_pressures,
)
from kneetribo.physics.foundation_layer import lumped_layer
from kneetribo.physics.ligament import (
    blankevoort_force_N,
    blankevoort_potential_energy_J,
    blankevoort_stiffness_N_per_m,
)
from kneetribo.solvers.equilibrium import (
    DEFAULT_SETTINGS,
    EquilibriumSettings,
    SolveReport,
    solve_equilibrium,
)

#: The five secondary tibiofemoral coordinates of DM.osim (knee_r).
TIBIOFEMORAL_SECONDARY = ("knee_add_r", "knee_rot_r", "knee_tx_r", "knee_ty_r", "knee_tz_r")
#: The six patellofemoral coordinates of DM.osim (pf_r).
PATELLOFEMORAL_SECONDARY = ("pf_flex_r", "pf_rot_r", "pf_tilt_r", "pf_tx_r", "pf_ty_r",
                            "pf_tz_r")
#: Rotational secondary coordinates of DM.osim (the others are translations in m).
ROTATIONAL_COORDINATES = frozenset({"knee_flex_r", "knee_add_r", "knee_rot_r", "pf_flex_r",
                                    "pf_rot_r", "pf_tilt_r"})

#: DM implant files (Grand Challenge DM ``implant/``: metres, the implant frames of DM.osim).
DM_INSERT_MESH = "tibial_insert_contact.stl"
DM_FEMUR_MESH = "femoral_component_contact.stl"


@dataclass(frozen=True)
class EquilibriumResult:
    """One solved frame.

    Attributes
    ----------
    primary : dict
        The given primary coordinates (rad, m).
    coordinates : dict
        The solved secondary coordinates (rad, m).
    report : SolveReport
    evaluation : Evaluation
        Generalized forces at the solution.
    cop_ap_m : dict
        Per compartment (``medial``, ``lateral``, ``total``) the centre of pressure along the
        tibia's anterior axis [m] (anterior positive, from the insert-frame origin; NaN without
        contact).
    cop_insert_m : dict
        Centres of pressure in the insert frame (x posterior, y up, z medial) [m].
    contact_force_N : dict
        Per compartment the magnitude of the contact force [N].
    primary_gf : dict
        Generalized forces of ligaments + contact + load on the primary knee coordinates
        (``knee_flex_r``: the passive moment of the joint on the tibia about the flexion
        axis, N m, positive flexing; a negative value is an extension moment that the
        flexors, or the load, must balance).
    """

    primary: dict
    coordinates: dict
    report: SolveReport
    evaluation: Evaluation
    cop_ap_m: dict
    cop_insert_m: dict
    contact_force_N: dict
    primary_gf: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ContactPair:
    """A target (pressure-carrying) mesh on one frame and a rigid casting mesh on another.

    Frames are OpenSim component paths; the meshes are given in those frames.
    """

    name: str
    target: ContactMesh
    casting: ContactMesh
    target_frame: str
    casting_frame: str
    compartments: Mapping[str, np.ndarray] = field(default_factory=dict)


def dm_contact_pair(dm, implant_dir, force_name: str, mesh_name: str, mesh_file: str, *,
                    femur=None) -> ContactPair:
    """One of DM.osim's ``Smith2018ArticularContactForce`` pairs as a :class:`ContactPair`:
    the mesh ``mesh_file`` (of DM.osim's contact mesh ``mesh_name``) carrying the pressure,
    on the femoral component as the rigid casting body, with OpenSim-JAM's lumped layer of
    the two meshes' properties when the force uses it; the compartments split at ``z = 0``
    for the tibiofemoral pair (``knee_contact``). ``femur`` is an already read femoral
    component mesh (read from ``implant_dir`` otherwise)."""
    from kneetribo.io.contact_mesh import read_contact_mesh

    implant_dir = Path(implant_dir)
    meshes = {m.name: m for m in dm.contact_meshes}
    force = next(f for f in dm.contact_forces if f.name == force_name)
    own, fem = meshes[mesh_name], meshes["femur_implant"]
    if force.use_lumped_contact_model is False:
        e, nu, h = own.elastic_modulus_Pa, own.poissons_ratio, own.thickness_m
    else:
        e, nu, h = lumped_layer(own.elastic_modulus_Pa, own.poissons_ratio, own.thickness_m,
                                fem.elastic_modulus_Pa, fem.poissons_ratio, fem.thickness_m)
    target = read_contact_mesh(implant_dir / mesh_file, thickness_m=h, youngs_modulus_Pa=e,
                               poisson_ratio=nu)
    if femur is None:
        femur = read_contact_mesh(implant_dir / DM_FEMUR_MESH)
    masks = compartment_masks(target, axis=(0, 0, 1)) if force_name == "knee_contact" else {}
    return ContactPair(name=force_name, target=target, casting=femur, target_frame=own.frame,
                       casting_frame=fem.frame, compartments=masks)


@dataclass(frozen=True)
class TibiaLoad:
    """A force fixed in a body frame, applied at a point of that body (a follower load).

    ``force_N``, ``point_m`` and ``moment_Nm`` (a free couple, added to the moment of the force
    about the point) in the body frame; the body must be the target side of the contact pair
    (DM: ``tibia_r``). A compressive load along the tibia's long axis is
    ``TibiaLoad.compressive(N)``: ``N`` along +y of ``tibia_r`` (pushing the tibia towards the
    femur) at the tibia origin (the knee joint centre of DM.osim).
    """

    force_N: tuple[float, float, float]
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    body: str = "/bodyset/tibia_r"
    moment_Nm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def compressive(cls, magnitude_N: float) -> TibiaLoad:
        return cls(force_N=(0.0, float(magnitude_N), 0.0))


def _frame(osim, model, path):
    return osim.Frame.safeDownCast(model.getComponent(path))


def _transform(frame, state):
    t = frame.getTransformInGround(state)
    rot = t.R()
    r = np.array([[rot.get(a, b) for b in range(3)] for a in range(3)])
    return r, t.p().to_numpy()


class KneeEquilibrium:
    """Secondary-coordinate equilibrium of an OpenSim knee with ligaments and EF contact.

    Parameters
    ----------
    model_path : str or pathlib.Path
        A loadable copy of the model with its ligaments
        (:func:`~kneetribo.msk.knee.model.write_stripped_model` with ``keep_ligaments=True``).
    definition : kneetribo.msk.knee.model.OsimModelDefinition
        The model's definition (ligament parameters, coordinate defaults, springs).
    contact : ContactPair
        The articular contact (DM: insert on ``tibia_implant``, femoral component on
        ``femur_implant``).
    secondary : sequence of str
        Coordinates solved (default: the five tibiofemoral ones).
    ligaments : sequence of str, optional
        Bundles included (default: all; :meth:`from_dm` leaves out the patellar ones).
    anterior_frame : str, optional
        Frame whose +x axis is anterior, for the AP centre of pressure (``/bodyset/tibia_r``).
    settings : EquilibriumSettings
    """

    def __init__(self, model_path, definition, contact: ContactPair, *,
                 secondary: Sequence[str] = TIBIOFEMORAL_SECONDARY,
                 ligaments: Sequence[str] | None = None,
                 anterior_frame: str = "/bodyset/tibia_r",
                 settings: EquilibriumSettings = DEFAULT_SETTINGS):
        import opensim as osim

        osim.Logger.setLevelString("error")  # the missing display meshes warn ~200 times
        self._osim = osim
        self.definition = definition
        self.settings = settings
        self.contact = contact
        self.model = osim.Model(str(model_path))
        self.state = self.model.initSystem()
        coord_set = self.model.getCoordinateSet()
        self._coords = {c.getName(): c for c in
                        (coord_set.get(i) for i in range(coord_set.getSize()))}
        self.secondary = tuple(secondary)
        missing = [c for c in self.secondary if c not in self._coords]
        if missing:
            raise EquilibriumError(f"secondary coordinates {missing} not in the model")
        self.rotational = np.array([c in ROTATIONAL_COORDINATES for c in self.secondary])
        self.defaults = {c.name: c.default_value for c in definition.coordinates}
        bundles = {b.name: b for b in definition.ligaments}
        names = tuple(bundles) if ligaments is None else tuple(ligaments)
        unknown = [n for n in names if n not in bundles]
        if unknown:
            raise EquilibriumError(f"ligaments {unknown[:5]} not in the model definition")
        forces = self.model.getForceSet()
        self.ligament_names = names
        self._paths = [osim.GeometryPath.safeDownCast(
            osim.Blankevoort1991Ligament.safeDownCast(forces.get(n)).get_path()) for n in names]
        b = [bundles[n] for n in names]
        self.slack_length_m = np.array([x.slack_length_m for x in b])
        self.linear_stiffness_N = np.array([x.linear_stiffness_N for x in b])
        self.transition_strain = np.array([x.transition_strain for x in b])
        springs = {s.coordinate: s for s in definition.coordinate_springs}
        self._spring_k = np.array([springs[c].stiffness if c in springs else 0.0
                                   for c in self.secondary])
        self._spring_rest = np.array([springs[c].rest_length if c in springs else 0.0
                                      for c in self.secondary])
        self._target = _frame(osim, self.model, contact.target_frame)
        self._casting = _frame(osim, self.model, contact.casting_frame)
        self.set_primary({})
        # fixed pose of the load body in the target frame
        self._load_body = None
        self._load_offset = None
        # tibia anterior axis in the target frame (for the AP centre of pressure)
        rt, _ = _transform(self._target, self.state)
        rb, _ = _transform(_frame(osim, self.model, anterior_frame), self.state)
        self.anterior_in_target = rt.T @ rb[:, 0]
        self._last_pressures = None
        #: primary coordinates whose generalized forces each solve reports
        self.primary_knee_coordinates = ("knee_flex_r",)

    # ---------------------------------------------------------------- construction helpers
    @classmethod
    def from_dm(cls, data_dir, workdir, *, settings: EquilibriumSettings = DEFAULT_SETTINGS,
                include_patellar_ligaments: bool = False, definition=None) -> KneeEquilibrium:
        """The DM knee of the Grand Challenge data: DM.osim with its ligaments, the implant
        contact meshes (``implant/tibial_insert_contact.stl`` on ``tibia_implant``,
        ``implant/femoral_component_contact.stl`` on ``femur_implant``; metres, implant
        frames), OpenSim-JAM's lumped layer of the two meshes' properties (46.3 MPa, 0.46,
        5 + 5 mm), compartments split at ``z = 0`` of the insert (+z medial).

        The patellofemoral coordinates are not solved: the data has no patellar-button
        contact mesh (``Patellar Button contact.stl`` of DM.osim is not distributed), so the
        patella cannot be held against the femur. With the patella frozen on the femur, the
        patellar tendon would stretch to strain 1.0 at 90° (docs/knee_model.md), so by default
        the bundles attached to the patella (PT, mPFL, lPFL) are left out: a relaxed extensor
        mechanism, whose tendon force in a passive knee is the passive quadriceps force.
        """
        from kneetribo.msk.knee.model import read_osim_model, write_stripped_model

        data_dir = Path(data_dir)
        dm_path = data_dir / "grand-challenge-dm" / "model" / "DM.osim"
        implant = data_dir / "grand-challenge-dm" / "implant"
        dm = definition or read_osim_model(dm_path)
        model_path = write_stripped_model(dm_path, workdir, keep_ligaments=True)
        pair = dm_contact_pair(dm, implant, "knee_contact", "tibia_implant", DM_INSERT_MESH)
        ligaments = [b.name for b in dm.ligaments
                     if include_patellar_ligaments or "patella_r" not in b.bodies]
        return cls(model_path, dm, pair, ligaments=ligaments, settings=settings)

    # ---------------------------------------------------------------- poses
    def set_primary(self, primary: Mapping[str, float]) -> None:
        """Every non-secondary coordinate at its default, then at the given values."""
        unknown = set(primary) - set(self._coords)
        if unknown:
            raise KeyError(f"unknown coordinates {sorted(unknown)}")
        clash = set(primary) & set(self.secondary)
        if clash:
            raise EquilibriumError(f"{sorted(clash)} are secondary (solved) coordinates")
        for name, coord in self._coords.items():
            value = primary.get(name, self.defaults.get(name, 0.0))
            coord.setValue(self.state, float(value), False)
            coord.setSpeedValue(self.state, 0.0)
        self.model.realizePosition(self.state)

    def _set_secondary(self, q) -> None:
        for name, value in zip(self.secondary, q, strict=True):
            self._coords[name].setValue(self.state, float(value), False)
        self.model.realizePosition(self.state)

    def _pose_data(self, q):
        self._set_secondary(q)
        lengths = np.array([p.getLength(self.state) for p in self._paths])
        pose = relative_pose(*_transform(self._casting, self.state),
                             *_transform(self._target, self.state))
        return lengths, pose

    def implant_pose(self, q=None):
        """Pose ``(R, p)`` of the target (insert) frame in the casting (femoral component)
        frame, ``x_casting = R x_target + p``, at secondary coordinates ``q`` (default: the
        current pose; the primary ones as last set)."""
        if q is not None:
            self._set_secondary(q)
        return relative_pose(*_transform(self._casting, self.state),
                             *_transform(self._target, self.state))

    def frame_rotation(self, frame: str, in_frame: str) -> np.ndarray:
        """Rotation of OpenSim frame ``frame`` in ``in_frame`` at the current pose
        (``v_in = R v_frame``; e.g. the femoral flexion axis in the tibia frame)."""
        ra, _ = _transform(_frame(self._osim, self.model, in_frame), self.state)
        rb, _ = _transform(_frame(self._osim, self.model, frame), self.state)
        return ra.T @ rb

    def default_secondary(self) -> np.ndarray:
        return np.array([self.defaults[c] for c in self.secondary])

    # ---------------------------------------------------------------- generalized forces
    def _external(self, external) -> np.ndarray:
        """Constant generalized forces (array in ``secondary`` order or a mapping)."""
        return external_generalized_forces(external, self.secondary)

    def primary_generalized_forces(self, evaluation: Evaluation, names: Sequence[str], *,
                                   load: TibiaLoad | None = None) -> dict:
        """Generalized forces of ligaments + contact + load on *primary* coordinates at a
        solved pose (e.g. the passive flexion moment on ``knee_flex_r``, N m): what muscles
        and external loads must balance in a gait frame (the FDK coupling term)."""
        s = self.settings
        q = evaluation.q
        total = evaluation.contact["total"]
        wrench = self._load_in_target(load)
        out = {}
        for name in names:
            coord = self._coords[name]
            v0 = coord.getValue(self.state)
            h = s.fd_rotation_rad if name in ROTATIONAL_COORDINATES else s.fd_translation_m
            data = []
            for sign in (1.0, -1.0, 0.0):
                coord.setValue(self.state, v0 + sign * h, False)
                data.append(self._pose_data(q))
            (lp, posep), (lm, posem), (_, pose0) = data
            twist = twist_central_difference(posep, posem, pose0, h)[None, :]
            tau = -((lp - lm) / (2 * h)) @ evaluation.ligament_force_N
            tau += wrench_generalized_forces(total.force_N, total.moment_Nm, twist)[0]
            if wrench is not None:
                tau += wrench_generalized_forces(wrench[0], wrench[1], twist)[0]
            out[name] = float(tau)
        self._set_secondary(q)
        return out

    def _load_in_target(self, load: TibiaLoad | None):
        if load is None:
            return None
        if self._load_body != load.body:
            body = _frame(self._osim, self.model, load.body)
            rt, pt = _transform(self._target, self.state)
            rb, pb = _transform(body, self.state)
            self._load_offset = (rt.T @ rb, rt.T @ (pb - pt))
            self._load_body = load.body
        r, p = self._load_offset
        f = r @ np.asarray(load.force_N, dtype=float)
        x = r @ np.asarray(load.point_m, dtype=float) + p
        return f, np.cross(x, f) + r @ np.asarray(load.moment_Nm, dtype=float)

    def evaluate(self, q, *, load: TibiaLoad | None = None, external=None,
                 with_jacobian: bool = True) -> Evaluation:
        """Generalized forces at secondary coordinates ``q`` (primary set by
        :meth:`set_primary`)."""
        s = self.settings
        q = np.asarray(q, dtype=float)
        n = len(q)
        l0, pose0 = self._pose_data(q)
        a = np.empty((n, len(l0)))
        curv = np.empty((n, len(l0)))
        twists = np.empty((n, 6))
        for k in range(n):
            h = s.fd_rotation_rad if self.rotational[k] else s.fd_translation_m
            dq = np.zeros(n)
            dq[k] = h
            lp, posep = self._pose_data(q + dq)
            lm, posem = self._pose_data(q - dq)
            a[k], curv[k] = length_derivatives(lp, lm, l0, h)
            twists[k] = twist_central_difference(posep, posem, pose0, h)
        self._set_secondary(q)
        force = blankevoort_force_N(l0, self.slack_length_m, self.linear_stiffness_N,
                                    self.transition_strain)
        tau_lig = -a @ force
        # contact: casting (femur) pose in the target (insert) frame
        r_m, p_m = pose0
        fp = contact_pressures(self.contact.target, self.contact.casting, r_m.T, -r_m.T @ p_m,
                               max_depth_m=s.max_depth_m, previous=self._last_pressures)
        self._last_pressures = fp  # warm start of the ray search (same result, less work)
        loads = contact_loads(self.contact.target, fp, self.contact.compartments)
        total = loads["total"]
        tau_c = wrench_generalized_forces(total.force_N, total.moment_Nm, twists)
        wrench = self._load_in_target(load)
        tau_load = (np.zeros(n) if wrench is None
                    else wrench_generalized_forces(wrench[0], wrench[1], twists))
        tau_spring = -self._spring_k * (q - self._spring_rest)
        tau_ext = self._external(external)
        residual = tau_lig + tau_c + tau_load + tau_spring + tau_ext
        if with_jacobian:
            dfdl = blankevoort_stiffness_N_per_m(l0, self.slack_length_m,
                                                 self.linear_stiffness_N,
                                                 self.transition_strain)
            jac = ligament_spring_stiffness(a, curv, force, dfdl, self._spring_k)
            jac += contact_generalized_stiffness(contact_jacobian(self.contact.target, fp),
                                                 twists)
        else:
            jac = np.full((n, n), np.nan)
        return Evaluation(q=q, residual=residual, jacobian=jac, ligament_gf=tau_lig,
                          contact_gf=tau_c, load_gf=tau_load, spring_gf=tau_spring,
                          external_gf=tau_ext, ligament_force_N=force, contact=loads,
                          max_depth_m=float(fp.depth_m.max()))

    def potential_energy_J(self, q, *, load: TibiaLoad | None = None, external=None) -> float:
        """Ligament strain energy + foundation energy - work of the constant external
        generalized forces [J] (the follower ``load`` is not conservative and is left out)."""
        if load is not None:
            raise EquilibriumError("a follower load has no potential; use external forces")
        q = np.asarray(q, dtype=float)
        lengths, (r_m, p_m) = self._pose_data(q)
        u_lig = float(blankevoort_potential_energy_J(
            lengths, self.slack_length_m, self.linear_stiffness_N,
            self.transition_strain).sum())
        fp = contact_pressures(self.contact.target, self.contact.casting, r_m.T, -r_m.T @ p_m,
                               max_depth_m=self.settings.max_depth_m)
        u_c = foundation_energy_J(self.contact.target, fp.depth_m)
        u_s = float(0.5 * self._spring_k @ (q - self._spring_rest) ** 2)
        w = 0.0 if external is None else float(np.asarray(external, dtype=float) @ q)
        return u_lig + u_c + u_s - w

    # ---------------------------------------------------------------- solves
    def solve(self, primary: Mapping[str, float], *, initial=None,
              load: TibiaLoad | None = None, external=None) -> EquilibriumResult:
        """Equilibrium of the secondary coordinates for the given primary ones.

        Parameters
        ----------
        primary : mapping
            Values of non-secondary coordinates (others at their defaults).
        initial : array_like, optional
            Start (warm start); default the model's default secondary pose (passive settle).
        load : TibiaLoad, optional
            A load on the tibia (e.g. ``TibiaLoad.compressive(50)``).
        external : array_like, optional
            Constant generalized forces on the secondary coordinates (N, N m).
        """
        self.set_primary(primary)
        q0 = self.default_secondary() if initial is None else np.asarray(initial, dtype=float)
        ev, report = solve_equilibrium(
            lambda q: self.evaluate(q, load=load, external=external), q0, self.rotational,
            self.settings)
        self._set_secondary(ev.q)
        names = [c for c in self.primary_knee_coordinates if c in self._coords]
        gf = self.primary_generalized_forces(ev, names, load=load) if names else {}
        return self._result(primary, ev, report, gf)

    def _result(self, primary, ev: Evaluation, report: SolveReport,
                primary_gf=None) -> EquilibriumResult:
        cop_ap, cop, force = {}, {}, {}
        for name, c in ev.contact.items():
            cop[name] = c.centre_of_pressure_m
            cop_ap[name] = float(c.centre_of_pressure_m @ self.anterior_in_target)
            force[name] = c.force_magnitude_N
        return EquilibriumResult(
            primary=dict(primary), coordinates=dict(zip(self.secondary, map(float, ev.q),
                                                        strict=True)),
            report=report, evaluation=ev, cop_ap_m=cop_ap, cop_insert_m=cop,
            contact_force_N=force, primary_gf=dict(primary_gf or {}))
