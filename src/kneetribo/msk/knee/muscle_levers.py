"""Muscle moment arms and loads below the knee of a stage-1 model, frame by frame (OpenSim).

The force-dependent knee (:mod:`kneetribo.msk.knee.force_dependent_knee`) needs, for every muscle
of the leg in a gait frame,

- its moment arms about the leg's coordinates (hip, knee, ankle, subtalar, mtp), from
  OpenSim's ``Muscle.computeMomentArm`` (which follows the Rajagopal model's patella
  coupler, so the quadriceps have their knee moment arm), and
- the force and moment that one newton of its tension puts on the leg *below the knee*
  (tibia, talus, calcaneus, toes taken as one body; :func:`path_wrench_on_bodies`), in the
  tibia frame about the knee joint's child-frame origin — the point and frame of OpenSim's
  JointReaction, so that a change of muscle force changes the knee reaction by ``-ΔF w``.

The pose comes from the inverse-kinematics motion (every coordinate, the coupled ``_beta``
ones included), interpolated at the frame's time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneetribo.io.sto import read_sto
from kneetribo.msk.knee.generalized_forces import path_wrench_on_bodies
from kneetribo.msk.knee.model import current_path_points

#: Leg coordinates whose equations the muscles must keep balanced (suffix ``_r``/``_l``).
LEG_COORDINATES = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle",
                   "subtalar_angle", "mtp_angle")
#: Bodies below the knee (suffix added).
DISTAL_BODIES = ("tibia", "talus", "calcn", "toes")


@dataclass(frozen=True)
class MuscleLevers:
    """Moment arms and unit loads below the knee of every muscle in one frame.

    Attributes
    ----------
    muscles : tuple of str
    coordinates : tuple of str
    moment_arms_m : (k, m) array
        ``d`` of the muscle's generalized force per newton about each coordinate [m].
    distal_force_N_per_N, distal_moment_Nm_per_N : (m, 3) arrays
        Force [N/N] and moment [N m/N] of one newton of tension on the leg below the knee,
        in the tibia frame, moment about the knee joint's child-frame origin.
    """

    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    moment_arms_m: np.ndarray
    distal_force_N_per_N: np.ndarray
    distal_moment_Nm_per_N: np.ndarray


class MuscleLeverEvaluator:
    """Evaluates :class:`MuscleLevers` on a stage-1 model along its IK motion.

    Parameters
    ----------
    model_path : path-like
        The stage-1 (scaled) model.
    motion_path : path-like
        Its inverse-kinematics motion (``.mot``; degrees where ``inDegrees=yes``).
    side : {"right", "left"}
    muscles : sequence of str, optional
        Default: every muscle whose name ends with the side suffix.
    knee_joint : str, optional
        Default ``walker_knee_<s>``.
    """

    def __init__(self, model_path, motion_path, *, side: str = "right",
                 muscles: Sequence[str] | None = None, knee_joint: str | None = None):
        import opensim as osim

        self._osim = osim
        s = "r" if side == "right" else "l"
        self.side = side
        self.model = osim.Model(str(Path(model_path)))
        self.state = self.model.initSystem()
        ms = self.model.getMuscles()
        available = [ms.get(i).getName() for i in range(ms.getSize())]
        if muscles is None:
            muscles = [n for n in available if n.endswith(f"_{s}")]
        missing = [n for n in muscles if n not in available]
        if missing:
            raise ValueError(f"{model_path}: no muscle(s) {missing}")
        self.muscles = tuple(muscles)
        self._muscles = [ms.get(n) for n in self.muscles]
        cs = self.model.getCoordinateSet()
        names = [cs.get(i).getName() for i in range(cs.getSize())]
        self.coordinates = tuple(f"{c}_{s}" for c in LEG_COORDINATES if f"{c}_{s}" in names)
        self._coord_objs = [cs.get(c) for c in self.coordinates]
        self._all_coords = {n: cs.get(n) for n in names}
        self.distal_bodies = {f"{b}_{s}" for b in DISTAL_BODIES}
        joint = knee_joint or f"walker_knee_{s}"
        self._knee_child = self.model.getJointSet().get(joint).getChildFrame()
        self._tibia = self.model.getBodySet().get(f"tibia_{s}")
        motion = read_sto(motion_path)
        self._time = np.asarray(motion.time_s, dtype=float)
        self._values = {}
        for n in names:
            if n not in motion.labels:
                continue
            v = np.asarray(motion.column(n), dtype=float)
            if motion.in_degrees and cs.get(n).getMotionType() == 1:  # rotational
                v = np.radians(v)
            self._values[n] = v

    def set_time(self, time_s: float) -> None:
        """Pose every coordinate at ``time_s`` (linear interpolation of the motion)."""
        for n, v in self._values.items():
            self._all_coords[n].setValue(self.state, float(np.interp(time_s, self._time, v)),
                                         False)
        # no assemble(): the IK motion already satisfies the patella coupler (its _beta
        # columns), and re-assembling to 1e-10 fails noisily on some frames
        self.model.realizePosition(self.state)

    def evaluate(self, time_s: float) -> MuscleLevers:
        """:class:`MuscleLevers` at ``time_s``."""
        self.set_time(time_s)
        s = self.state
        arms = np.array([[m.computeMomentArm(s, c) for m in self._muscles]
                         for c in self._coord_objs])
        origin = self._knee_child.getPositionInGround(s).to_numpy()
        rot = self._tibia.getTransformInGround(s).R()
        r = np.array([[rot.get(a, b) for b in range(3)] for a in range(3)])
        forces = np.zeros((len(self._muscles), 3))
        moments = np.zeros((len(self._muscles), 3))
        for i, m in enumerate(self._muscles):
            pts, bodies = current_path_points(m.getGeometryPath(), s)
            f, mo = path_wrench_on_bodies(pts, bodies, 1.0, self.distal_bodies, origin)
            forces[i], moments[i] = r.T @ f, r.T @ mo
        return MuscleLevers(self.muscles, self.coordinates, arms, forces, moments)


__all__ = ["DISTAL_BODIES", "LEG_COORDINATES", "MuscleLeverEvaluator", "MuscleLevers"]
