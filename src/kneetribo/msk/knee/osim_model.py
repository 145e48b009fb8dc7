"""Immutable definitions of an OpenSim(-JAM) model's parts, as read from its XML.

Bodies, joints (with coordinates and SpatialTransform axes), muscles, ligament bundles
(``Blankevoort1991Ligament``), wrap objects, contact meshes and forces
(``Smith2018ContactMesh``, ``Smith2018ArticularContactForce``). Read by
:func:`kneetribo.msk.knee.osim_reader.read_osim_model`; see :mod:`kneetribo.msk.knee.model`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

#: OpenSim-JAM classes plain OpenSim 4.6 cannot load.
JAM_CONTACT_CLASSES = ("Smith2018ArticularContactForce", "Smith2018ContactMesh")
#: The ligament class (OpenSim core since 4.x, originally OpenSim-JAM).
LIGAMENT_CLASS = "Blankevoort1991Ligament"
#: Muscle classes the reader lists.
MUSCLE_CLASSES = (
    "Millard2012EquilibriumMuscle", "Millard2012AccelerationMuscle", "Thelen2003Muscle",
    "DeGrooteFregly2016Muscle", "RigidTendonMuscle", "Schutte1993Muscle_Deprecated",
    "Delp1990Muscle_Deprecated", "McKayMuscle",
)
#: Wrap object classes of OpenSim.
WRAP_CLASSES = ("WrapEllipsoid", "WrapCylinder", "WrapSphere", "WrapTorus")
#: Joint classes of OpenSim.
JOINT_CLASSES = (
    "CustomJoint", "PinJoint", "WeldJoint", "BallJoint", "FreeJoint", "UniversalJoint",
    "PlanarJoint", "SliderJoint", "GimbalJoint", "EllipsoidJoint", "ScapulothoracicJoint",
)
#: The tibiofemoral joint of DM.osim.
TIBIOFEMORAL_JOINT = "knee_r"
#: The patellofemoral joint of DM.osim.
PATELLOFEMORAL_JOINT = "pf_r"


class OsimModelError(ValueError):
    """An OpenSim model file lacks an element this reader needs, or holds an invalid value."""


# --------------------------------------------------------------------------------------------
# dataclasses
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BodyDefinition:
    """A rigid body: mass [kg], mass centre [m] and inertia [kg m²] in the body frame.

    ``inertia_kg_m2`` holds ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` (OpenSim's order; products
    are 0 when the file gives only the three moments).
    """

    name: str
    mass_kg: float
    mass_center_m: tuple[float, float, float]
    inertia_kg_m2: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class OffsetFrame:
    """A PhysicalOffsetFrame: pose of the frame in its parent (translation [m], XYZ body-fixed
    Euler angles [rad])."""

    name: str
    parent: str
    translation_m: tuple[float, float, float]
    orientation_rad: tuple[float, float, float]


@dataclass(frozen=True)
class CoordinateDefinition:
    """A generalized coordinate: default value, range (rad or m), flags."""

    name: str
    joint: str
    default_value: float
    range: tuple[float, float]
    locked: bool
    clamped: bool
    prescribed: bool


@dataclass(frozen=True)
class TransformAxisDefinition:
    """One axis of a CustomJoint's SpatialTransform.

    ``function_parameters`` holds the function's numeric children (``coefficients`` of a
    LinearFunction, ``value`` of a Constant, ``x``/``y`` of a SimmSpline, ...).
    """

    name: str
    coordinates: tuple[str, ...]
    axis: tuple[float, float, float]
    function_type: str
    function_parameters: Mapping[str, tuple[float, ...]]


@dataclass(frozen=True)
class JointDefinition:
    """A joint: parent and child frames (with their offsets), coordinates, transform axes."""

    name: str
    joint_type: str
    parent_frame: str
    child_frame: str
    parent_body: str
    child_body: str
    frames: tuple[OffsetFrame, ...]
    coordinates: tuple[CoordinateDefinition, ...]
    transform_axes: tuple[TransformAxisDefinition, ...]

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.coordinates)


@dataclass(frozen=True)
class MuscleDefinition:
    """A muscle: class name and maximum isometric force [N]."""

    name: str
    muscle_type: str
    max_isometric_force_N: float


@dataclass(frozen=True)
class WrapObjectDefinition:
    """A wrap object attached to a body.

    ``dimensions_m`` are the semi-axes of a WrapEllipsoid, ``(radius, length)`` of a
    WrapCylinder, ``(radius,)`` of a WrapSphere, ``(inner_radius, outer_radius)`` of a
    WrapTorus.
    """

    name: str
    wrap_type: str
    body: str
    translation_m: tuple[float, float, float]
    xyz_body_rotation_rad: tuple[float, float, float]
    quadrant: str
    active: bool
    dimensions_m: tuple[float, ...]


@dataclass(frozen=True)
class PathPointDefinition:
    """A fixed path point: its frame (socket path), the body that frame is on, location [m]."""

    name: str
    frame: str
    body: str
    location_m: tuple[float, float, float]


@dataclass(frozen=True)
class PathWrapDefinition:
    """A PathWrap entry of a GeometryPath: the wrap object used and the method."""

    wrap_object: str
    method: str
    range: tuple[int, int] | None


@dataclass(frozen=True)
class LigamentBundle:
    """One ``Blankevoort1991Ligament`` bundle with its parameters and path.

    ``linear_stiffness_N`` is force per unit strain; ``transition_strain`` and
    ``damping_coefficient_N_s`` take OpenSim's defaults (0.06, 0.003) when the file omits them
    (``*_from_file`` tells which).
    """

    name: str
    linear_stiffness_N: float
    slack_length_m: float
    transition_strain: float
    damping_coefficient_N_s: float
    applies_force: bool
    path_points: tuple[PathPointDefinition, ...]
    path_wraps: tuple[PathWrapDefinition, ...]
    transition_strain_from_file: bool = False
    damping_coefficient_from_file: bool = False

    @property
    def group(self) -> str:
        """Ligament of the bundle: its name without trailing digits (``MCLs3`` → ``MCLs``)."""
        return self.name.rstrip("0123456789") or self.name

    @property
    def bodies(self) -> tuple[str, ...]:
        """Bodies of the path points, in path order."""
        return tuple(p.body for p in self.path_points)


@dataclass(frozen=True)
class ContactMeshDefinition:
    """A ``Smith2018ContactMesh``: mesh file, elastic layer properties, frame."""

    name: str
    frame: str
    body: str
    mesh_file: str
    elastic_modulus_Pa: float
    poissons_ratio: float
    thickness_m: float
    scale_factors: tuple[float, float, float]
    frame_definition: OffsetFrame | None


@dataclass(frozen=True)
class ContactForceDefinition:
    """A ``Smith2018ArticularContactForce``: casting and target meshes and its options."""

    name: str
    casting_mesh: str
    target_mesh: str
    min_proximity_m: float | None
    max_proximity_m: float | None
    elastic_foundation_formulation: str | None
    use_lumped_contact_model: bool | None


@dataclass(frozen=True)
class CoordinateSpringDefinition:
    """A ``SpringGeneralizedForce`` on one coordinate (DM.osim: viscous dampers on the
    secondary knee coordinates). Units per the coordinate: N m/rad, N m s/rad or N/m, N s/m."""

    name: str
    coordinate: str
    stiffness: float
    rest_length: float
    viscosity: float


@dataclass(frozen=True)
class OsimModelDefinition:
    """What :func:`read_osim_model` read from a model file."""

    path: Path
    name: str
    bodies: tuple[BodyDefinition, ...]
    joints: tuple[JointDefinition, ...]
    muscles: tuple[MuscleDefinition, ...]
    ligaments: tuple[LigamentBundle, ...]
    wrap_objects: tuple[WrapObjectDefinition, ...]
    contact_meshes: tuple[ContactMeshDefinition, ...]
    contact_forces: tuple[ContactForceDefinition, ...]
    coordinate_springs: tuple[CoordinateSpringDefinition, ...] = field(default=())
    other_forces: tuple[tuple[str, str], ...] = field(default=())

    @property
    def coordinates(self) -> tuple[CoordinateDefinition, ...]:
        return tuple(c for j in self.joints for c in j.coordinates)

    def joint(self, name: str) -> JointDefinition:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"no joint {name!r} in {self.path.name}")

    def body(self, name: str) -> BodyDefinition:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"no body {name!r} in {self.path.name}")

    def wrap_object(self, name: str) -> WrapObjectDefinition:
        for w in self.wrap_objects:
            if w.name == name:
                return w
        raise KeyError(f"no wrap object {name!r} in {self.path.name}")

    def ligament_wrap_objects(self) -> tuple[WrapObjectDefinition, ...]:
        """Wrap objects used by at least one ligament bundle."""
        used = {w.wrap_object for lig in self.ligaments for w in lig.path_wraps}
        return tuple(w for w in self.wrap_objects if w.name in used)


