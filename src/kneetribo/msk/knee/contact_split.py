"""Medial/lateral contact forces and contact paths of a gait cycle from DM's implant contact.

For every frame of a stage-1 cycle the knee joint reaction (the force and moment *of the
femur on the tibia*, tibia frame, about the knee centre: OpenSim's JointReaction of the 1-DOF
``walker_knee_r`` of the scaled Rajagopal model) is placed on DM's six-degree-of-freedom
implant knee (:class:`~kneetribo.msk.knee.equilibrium.KneeEquilibrium`, DM.osim geometry) at
the cycle's knee flexion, and the five secondary coordinates (add/abduction, IE rotation, the
three translations) are solved for equilibrium of ligaments, elastic-foundation contact and
that load. The contact pressures then give each compartment's force vector, centre of
pressure (CoP), contact area and peak pressure: the medial/lateral split *from the implant
contact* instead of the free-body split over a fixed spacing
(:func:`kneetribo.physics.load_split.split_medial_lateral`).

Frames and signs
----------------
- **Source frame** (stage 1): the tibia body frame of the scaled Rajagopal model, ``x``
  anterior, ``y`` superior (along the tibia, ankle to knee), ``z`` to the right (lateral for a
  right knee); force and moment of the femur on the tibia, the moment about the walker knee's
  child-frame origin (JointReaction's ``p``, the knee centre).
- **DM frame**: DM's ``tibia_r`` body frame, the same anatomical convention; its origin is
  DM's knee centre (the child frame of DM's ``knee_r``). The map
  (:class:`ReactionFrameMap`) is a rotation and the point where the reaction's reference
  point sits in DM's tibia frame. Default (:meth:`ReactionFrameMap.from_scaled_model`): the
  two tibia *body* frames are identified (identity rotation) and the reaction acts at the
  walker knee's child-frame origin with its coordinates in the source tibia frame — the
  ankle centre has the same coordinates in both tibia frames ((−10.1, −404, 0) mm: DM.osim
  and the scaled Rajagopal model share the generic tibia frame), so this transfers the
  wrench to the same place on the bone. For the DM runs that point is (−8.2, −3.6, −1.5) mm
  (posterior, distal, medial of DM's knee centre); identifying the knee centres instead
  (``point_m = 0``) moves the load 1.5 mm laterally, i.e. ≈ −F_y × 1.5 mm ≈ 4 N m of
  frontal moment at the first peak (the sensitivity is reported in docs/knee_model.md).
  A left knee is mirrored into a right one (``z → −z``; moments, being axial vectors, as
  ``diag(−1, −1, 1)``).
- **External load**: the reaction is what contact and ligaments must supply to the tibia, so
  the load on the tibia of the equilibrium problem is its negative: ``F_ext = −R F_JR`` at the
  mapped point and ``M_ext = −R M_JR`` minus its component along DM's flexion axis (the
  femoral ``z`` axis of ``knee_r``'s parent frame, in the tibia frame at the previous frame's
  pose): the flexion moment is carried by the prescribed flexion (in a full FDK by the
  muscles), not by the secondary coordinates. Checks: a compressive reaction (``F_y < 0``)
  gives ``F_ext`` along +y of the tibia, which presses the insert onto the condyles; a
  femur-on-tibia ``M_x < 0`` (the reaction to the external adduction moment of gait on a
  right knee) gives ``M_ext,x > 0``, an adduction (varus) moment on the tibia, which loads the
  medial compartment more (asserted in ``tests/integration/test_contact_split_dm.py``).
- **Outputs** in the insert (``tibia_implant``) frame of DM: ``x`` posterior, ``y`` superior,
  ``z`` medial (right knee); forces are those *on the insert* (compressive: along −y).
  ``cop_ap_m`` along the tibia's anterior axis (anterior positive) and ``cop_ml_m`` along
  the insert's ``z`` (medial positive), both from the insert origin.

Frames that do not converge are kept and listed (:meth:`ContactSplitCycle.failed_frames`,
with the solver's reason), never dropped; one retry from DM's default secondary pose is made
before a frame is given up.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from kneetribo.errors import InputError
from kneetribo.msk.knee.equilibrium import KneeEquilibrium, TibiaLoad

#: DM's knee flexion axis: ``z`` of the parent frame of ``knee_r`` (femur_r_offset).
DM_FLEXION_FRAME = "/jointset/knee_r/femur_r_offset"
DM_TIBIA_FRAME = "/bodyset/tibia_r"
DM_FLEXION_COORDINATE = "knee_flex_r"
COMPARTMENTS = ("medial", "lateral")

_MIRROR_POLAR = np.diag([1.0, 1.0, -1.0])
_MIRROR_AXIAL = np.diag([-1.0, -1.0, 1.0])


# --------------------------------------------------------------------------------------------
# frame map (pure)
# --------------------------------------------------------------------------------------------


def remove_axis_component(moment, axis) -> np.ndarray:
    """``M - (M . e) e`` for a unit ``e`` along ``axis`` (rows of ``moment`` if 2-D)."""
    e = np.asarray(axis, dtype=float)
    n = np.linalg.norm(e)
    if not n > 0:
        raise InputError("the axis to remove must be non-zero")
    e = e / n
    m = np.asarray(moment, dtype=float)
    return m - np.multiply.outer(m @ e, e)


@dataclass(frozen=True)
class ReactionFrameMap:
    """Map of a stage-1 knee reaction (source tibia frame) to DM's tibia frame.

    Attributes
    ----------
    rotation : numpy.ndarray, shape (3, 3)
        ``v_DM = rotation @ v_source`` for a right knee (after mirroring a left one).
    point_m : tuple of float
        Where the reaction's reference point (the source knee centre) sits in DM's tibia
        frame [m].
    side : {"right", "left"}
        The source knee; a left knee is mirrored into a right one.
    """

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    side: str = "right"

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=float)
        if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-9) or \
                np.linalg.det(r) < 0:
            raise InputError("rotation must be a proper 3x3 rotation matrix")
        if self.side not in ("right", "left"):
            raise InputError(f"side must be 'right' or 'left', not {self.side!r}")

    @classmethod
    def from_scaled_model(cls, model_path, *, joint: str = "walker_knee_r",
                          side: str = "right") -> ReactionFrameMap:
        """Identity rotation, the reaction at ``joint``'s child-frame origin in the child body
        (read from the stage-1 model's XML; JointReaction's reference point)."""
        import xml.etree.ElementTree as ET

        root = ET.parse(model_path).getroot()
        node = next((j for j in root.iter() if j.get("name") == joint), None)
        if node is None:
            raise InputError(f"{model_path}: no joint named {joint!r}")
        child = (node.findtext("socket_child_frame") or "").strip()
        for frame in node.iter("PhysicalOffsetFrame"):
            if frame.get("name") == child:
                xyz = [float(v) for v in frame.findtext("translation").split()]
                if side == "left":
                    xyz[2] = -xyz[2]  # mirrored into a right knee, as the loads
                return cls(point_m=tuple(xyz), side=side)
        raise InputError(f"{model_path}: joint {joint!r} has no child offset frame {child!r}")

    def reaction_in_dm(self, force_N, moment_Nm) -> tuple[np.ndarray, np.ndarray]:
        """The femur-on-tibia reaction (force, moment about the knee centre) in DM's frame."""
        f = np.asarray(force_N, dtype=float)
        m = np.asarray(moment_Nm, dtype=float)
        if self.side == "left":
            f, m = f @ _MIRROR_POLAR.T, m @ _MIRROR_AXIAL.T
        r = np.asarray(self.rotation, dtype=float)
        return f @ r.T, m @ r.T

    def external_load(self, force_N, moment_Nm, flexion_axis=None) -> TibiaLoad:
        """The load on DM's tibia that contact and ligaments must balance: minus the reaction,
        at :attr:`point_m`, its moment without the component along ``flexion_axis`` (DM tibia
        frame; ``None`` keeps all three components)."""
        f, m = self.reaction_in_dm(force_N, moment_Nm)
        m_ext = -m if flexion_axis is None else remove_axis_component(-m, flexion_axis)
        return TibiaLoad(force_N=tuple(map(float, -f)), point_m=tuple(map(float, self.point_m)),
                         body=DM_TIBIA_FRAME, moment_Nm=tuple(map(float, m_ext)))


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContactSplitCycle:
    """Per-frame contact result of one cycle (row ``i`` = frame ``i``; SI units).

    Attributes
    ----------
    time_s, flexion_rad : (n,)
    frames : (n,) int
        Indices of the frames in the stage-1 cycle.
    reaction_force_N, reaction_moment_Nm : (n, 3)
        The stage-1 reaction (femur on tibia, source tibia frame).
    applied_force_N, applied_moment_Nm : (n, 3)
        The external load on DM's tibia (tibia frame; moment = the couple, flexion
        component removed).
    force_N : dict of (n, 3)
        ``medial`` / ``lateral`` / ``total``: contact force on the insert, insert frame.
    cop_insert_m : dict of (n, 3)
        Centre of pressure per compartment, insert frame.
    cop_femur_m : dict of (n, 3)
        The same points in the femoral-component frame (the path over the femur).
    cop_ap_m, cop_ml_m : dict of (n,)
        CoP along the tibia's anterior axis (anterior +) and the insert's z (medial +).
    contact_area_m2, peak_pressure_Pa : dict of (n,)
    secondary : (n, 5)
        The solved secondary coordinates (:attr:`secondary_names`; rad, m).
    implant_rotation, implant_translation_m : (n, 3, 3), (n, 3)
        Pose of the insert frame in the femoral-component frame (``x_f = R x_i + p``).
    ligament_force_total_N : (n,)
        Sum of the bundle tensions.
    force_residual_N, moment_residual_Nm : (n,)
    converged : (n,) bool
    status : tuple of str
        Solver reason per frame (``converged``, ``max_iterations``, ``stalled``, …; a frame
        solved only on the retry gets ``converged (retry)``).
    iterations : (n,) int
    time_per_frame_s : (n,)
        Wall time of the frame's solve(s).
    anterior_in_insert : (3,)
        The tibia's anterior axis in insert coordinates.
    """

    time_s: np.ndarray
    flexion_rad: np.ndarray
    frames: np.ndarray
    reaction_force_N: np.ndarray
    reaction_moment_Nm: np.ndarray
    applied_force_N: np.ndarray
    applied_moment_Nm: np.ndarray
    force_N: dict
    cop_insert_m: dict
    cop_femur_m: dict
    cop_ap_m: dict
    cop_ml_m: dict
    contact_area_m2: dict
    peak_pressure_Pa: dict
    secondary_names: tuple[str, ...]
    secondary: np.ndarray
    implant_rotation: np.ndarray
    implant_translation_m: np.ndarray
    ligament_force_total_N: np.ndarray
    force_residual_N: np.ndarray
    moment_residual_Nm: np.ndarray
    converged: np.ndarray
    status: tuple[str, ...]
    iterations: np.ndarray
    time_per_frame_s: np.ndarray
    anterior_in_insert: np.ndarray
    source: str = ""

    def force_magnitude_N(self, compartment: str) -> np.ndarray:
        return np.linalg.norm(self.force_N[compartment], axis=1)

    @property
    def medial_share(self) -> np.ndarray:
        """``|F_med| / (|F_med| + |F_lat|)`` per frame."""
        m, lat = self.force_magnitude_N("medial"), self.force_magnitude_N("lateral")
        with np.errstate(invalid="ignore", divide="ignore"):
            return m / (m + lat)

    def failed_frames(self) -> list[tuple[int, float, str]]:
        """``(frame index, time, reason)`` of every frame that did not converge."""
        return [(int(f), float(t), s) for f, t, s, c in
                zip(self.frames, self.time_s, self.status, self.converged, strict=True)
                if not c]

    def femoral_component_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the femoral component in the insert frame (the fluoroscopy's convention):
        rotations ``(n, 3, 3)`` and the femoral origin in insert coordinates ``(n, 3)``."""
        r = np.transpose(self.implant_rotation, (0, 2, 1))
        p = -np.einsum("nij,nj->ni", r, self.implant_translation_m)
        return r, p

    def table(self) -> list[dict]:
        rows = []
        for i in range(len(self.time_s)):
            rows.append({
                "frame": int(self.frames[i]), "time_s": float(self.time_s[i]),
                "flexion_deg": float(np.degrees(self.flexion_rad[i])),
                **{f"{c}_N": float(self.force_magnitude_N(c)[i])
                   for c in ("medial", "lateral", "total")},
                "medial_share": float(self.medial_share[i]),
                **{f"cop_ap_{c}_mm": 1e3 * float(self.cop_ap_m[c][i]) for c in COMPARTMENTS},
                **{f"cop_ml_{c}_mm": 1e3 * float(self.cop_ml_m[c][i]) for c in COMPARTMENTS},
                **{f"area_{c}_mm2": 1e6 * float(self.contact_area_m2[c][i])
                   for c in COMPARTMENTS},
                **{f"peak_{c}_MPa": 1e-6 * float(self.peak_pressure_Pa[c][i])
                   for c in COMPARTMENTS},
                **{n: float(v) for n, v in zip(self.secondary_names, self.secondary[i],
                                               strict=True)},
                "ligament_total_N": float(self.ligament_force_total_N[i]),
                "force_residual_N": float(self.force_residual_N[i]),
                "moment_residual_Nm": float(self.moment_residual_Nm[i]),
                "iterations": int(self.iterations[i]), "time_s_frame":
                    float(self.time_per_frame_s[i]), "status": self.status[i],
            })
        return rows

    def save_npz(self, path) -> None:
        """All arrays in one ``.npz`` (dict entries as ``<name>_<compartment>``)."""
        out = {}
        for name, value in self.__dict__.items():
            if isinstance(value, dict):
                for k, v in value.items():
                    out[f"{name}_{k}"] = np.asarray(v)
            elif isinstance(value, (tuple, str)):
                out[name] = np.asarray(value)
            else:
                out[name] = np.asarray(value)
        np.savez_compressed(path, **out)


# --------------------------------------------------------------------------------------------
# the per-frame solve
# --------------------------------------------------------------------------------------------


def _flexion_axis_in_tibia(knee: KneeEquilibrium) -> np.ndarray:
    return knee.frame_rotation(DM_FLEXION_FRAME, DM_TIBIA_FRAME)[:, 2]


def _retry_from_default(knee: KneeEquilibrium, primary, load: TibiaLoad, res):
    """A non-converged frame solved again from DM's default secondary pose: the result with
    the smaller force residual (a converged retry always), its status and the iterations of
    both solves; the knee left at the kept pose."""
    status = res.report.reason
    iters = res.report.iterations
    again = knee.solve(primary, initial=None, load=load)
    iters += again.report.iterations
    if again.report.converged or (again.report.force_residual_N
                                  < res.report.force_residual_N):
        res = again
        status = again.report.reason + (" (retry)" if again.report.converged else
                                        " (retry, first: " + status + ")")
    knee.implant_pose(np.array([res.coordinates[c] for c in knee.secondary]))
    return res, status, iters


def _frame_row(knee: KneeEquilibrium, res, load: TibiaLoad, status: str, iters: int,
               t0: float) -> dict:
    """One frame's solved pose, contact per compartment and solver outcome."""
    q = np.array([res.coordinates[c] for c in knee.secondary])
    rot, trans = knee.implant_pose(q)
    ev = res.evaluation
    row = {"q": q, "rot": rot, "trans": trans, "load": load, "status": status,
           "converged": res.report.converged, "iterations": iters,
           "fres": res.report.force_residual_N, "mres": res.report.moment_residual_Nm,
           "lig": float(ev.ligament_force_N.sum()), "time": time.perf_counter() - t0}
    for c in ("medial", "lateral", "total"):
        cl = ev.contact[c]
        row[f"F_{c}"] = cl.force_N
        row[f"cop_{c}"] = cl.centre_of_pressure_m
        row[f"area_{c}"] = cl.contact_area_m2
        row[f"peak_{c}"] = cl.peak_pressure_Pa
    return row


def _cycle_from_rows(knee: KneeEquilibrium, reaction, idx, flex, rows) -> ContactSplitCycle:
    """The per-frame rows as the arrays of a :class:`ContactSplitCycle`."""

    def col(key):
        return np.array([r[key] for r in rows])

    names = ("medial", "lateral", "total")
    cop = {c: col(f"cop_{c}") for c in names}
    rot = col("rot")
    trans = col("trans")
    a = np.asarray(knee.anterior_in_target, dtype=float)
    return ContactSplitCycle(
        time_s=np.asarray(reaction.time_s, dtype=float)[idx],
        flexion_rad=flex[idx],
        frames=idx,
        reaction_force_N=np.asarray(reaction.force_N, dtype=float)[idx],
        reaction_moment_Nm=np.asarray(reaction.moment_Nm, dtype=float)[idx],
        applied_force_N=np.array([r["load"].force_N for r in rows]),
        applied_moment_Nm=np.array([r["load"].moment_Nm for r in rows]),
        force_N={c: col(f"F_{c}") for c in names},
        cop_insert_m=cop,
        cop_femur_m={c: np.einsum("nij,nj->ni", rot, cop[c]) + trans for c in names},
        cop_ap_m={c: cop[c] @ a for c in names},
        cop_ml_m={c: cop[c][:, 2] for c in names},
        contact_area_m2={c: col(f"area_{c}") for c in names},
        peak_pressure_Pa={c: col(f"peak_{c}") for c in names},
        secondary_names=tuple(knee.secondary),
        secondary=col("q"),
        implant_rotation=rot,
        implant_translation_m=trans,
        ligament_force_total_N=col("lig"),
        force_residual_N=col("fres"),
        moment_residual_Nm=col("mres"),
        converged=col("converged").astype(bool),
        status=tuple(r["status"] for r in rows),
        iterations=col("iterations").astype(int),
        time_per_frame_s=col("time"),
        anterior_in_insert=a,
        source=getattr(reaction, "source", ""),
    )


def solve_contact_cycle(
    knee: KneeEquilibrium,
    reaction,
    *,
    frames: Sequence[int] | None = None,
    frame_map: ReactionFrameMap | None = None,
    remove_flexion_moment: bool = True,
    initial=None,
    retry: bool = True,
    progress: Callable[[int, int, object], None] | None = None,
) -> ContactSplitCycle:
    """Solve DM's secondary knee equilibrium under a stage-1 reaction, frame by frame.

    Parameters
    ----------
    knee : KneeEquilibrium
        DM's knee (:meth:`KneeEquilibrium.from_dm`).
    reaction : kneetribo.cycles.KneeReactionCycle
        The stage-1 cycle (force and moment of the femur on the tibia, knee pose).
    frames : sequence of int, optional
        Frames to solve (default: all), in this order, each warm-started from the previous.
    frame_map : ReactionFrameMap, optional
        Default: identity rotation, the knee centres identified, ``reaction.side``.
    remove_flexion_moment : bool
        Remove the moment component along DM's flexion axis (default; see the module doc).
    initial : array_like, optional
        Start of the first frame (default: DM's default secondary pose, i.e. a settle).
    retry : bool
        A frame that does not converge is solved again from DM's default secondary pose; the
        one with the smaller force residual is kept.
    progress : callable, optional
        ``progress(i, n, EquilibriumResult)`` after each frame.
    """
    fmap = frame_map or ReactionFrameMap(side=reaction.side)
    idx = np.arange(len(reaction.time_s)) if frames is None else np.asarray(frames, dtype=int)
    flex = np.asarray(reaction.pose["flexion_angle_rad"], dtype=float)
    n = len(idx)
    rows: list[dict] = []
    q = None if initial is None else np.asarray(initial, dtype=float)
    knee.set_primary({DM_FLEXION_COORDINATE: float(flex[idx[0]])})
    if q is not None:
        knee.implant_pose(q)
    for j, i in enumerate(idx):
        t0 = time.perf_counter()
        axis = _flexion_axis_in_tibia(knee) if remove_flexion_moment else None
        load = fmap.external_load(reaction.force_N[i], reaction.moment_Nm[i], axis)
        primary = {DM_FLEXION_COORDINATE: float(flex[i])}
        res = knee.solve(primary, initial=q, load=load)
        status, iters = res.report.reason, res.report.iterations
        if not res.report.converged and retry:
            res, status, iters = _retry_from_default(knee, primary, load, res)
        rows.append(_frame_row(knee, res, load, status, iters, t0))
        q = rows[-1]["q"]
        if progress is not None:
            progress(j, n, res)
    return _cycle_from_rows(knee, reaction, idx, flex, rows)


# --------------------------------------------------------------------------------------------
# fluoroscopy comparison
# --------------------------------------------------------------------------------------------


def body_fixed_xyz_angles(rotation) -> np.ndarray:
    """Angles ``(a, b, c)`` with ``R = R_x(a) R_y(b) R_z(c)`` (body-fixed x-y-z) [rad]."""
    r = np.asarray(rotation, dtype=float).reshape(-1, 3, 3)
    b = np.arcsin(np.clip(r[:, 0, 2], -1.0, 1.0))
    a = np.arctan2(-r[:, 1, 2], r[:, 2, 2])
    c = np.arctan2(-r[:, 0, 1], r[:, 0, 0])
    return np.column_stack([a, b, c])


def fluoroscopy_comparison(result: ContactSplitCycle, fluoro_path, *,
                           percent: np.ndarray | None = None) -> dict:
    """RMS differences to DM's fluoroscopy over the gait cycle (same convention).

    The fluoroscopy file holds the femoral component's pose in the insert frame: the origin
    (``knee_ant_r``, ``knee_sup_r``, ``knee_lat_r`` = insert ``x`` (posterior), ``y``, ``z``
    (medial)) and body-fixed ``x``, ``y``, ``z`` angles (columns ``knee_flex_r``,
    ``knee_add_r``, ``knee_rot_r``, despite their names; see :mod:`kneetribo.io.kinematics`):
    about the insert's posterior axis (varus–valgus), its vertical axis (IE) and its medial
    axis (flexion). The solved pose is decomposed the same way, so no sign mapping is needed.
    Time: the fluoroscopy in % of its gait cycle; the result's frames at
    ``percent`` (default: evenly spaced over 0–100 % of the cycle).
    """
    d = np.loadtxt(fluoro_path, skiprows=5)
    r, p = result.femoral_component_pose()
    ang = body_fixed_xyz_angles(r)
    n = len(result.time_s)
    pc = np.linspace(0.0, 100.0, n) if percent is None else np.asarray(percent, dtype=float)
    fl = {k: np.interp(pc, d[:, 0], d[:, j]) for j, k in enumerate(
        ("ap_m", "sup_m", "ml_m", "vv_rad", "ie_rad", "flex_rad"), start=1)}
    model = {"ap_m": p[:, 0], "sup_m": p[:, 1], "ml_m": p[:, 2], "vv_rad": ang[:, 0],
             "ie_rad": ang[:, 1], "flex_rad": ang[:, 2]}
    out = {"percent": pc, "model": model, "fluoroscopy": fl}
    for k in model:
        diff = model[k] - fl[k]
        out[f"rms_{k}"] = float(np.sqrt(np.mean(diff ** 2)))
        out[f"rms_{k}_offset_removed"] = float(np.std(diff))
        out[f"mean_diff_{k}"] = float(np.mean(diff))
    return out
