"""Read an OpenSim(-JAM) model's XML (e.g. DM.osim) without OpenSim, into
:mod:`kneetribo.msk.knee.osim_model` definitions; a missing required element raises
:class:`~kneetribo.msk.knee.osim_model.OsimModelError` naming it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

from kneetribo.msk.knee.osim_model import (
    JOINT_CLASSES,
    LIGAMENT_CLASS,
    MUSCLE_CLASSES,
    BodyDefinition,
    ContactForceDefinition,
    ContactMeshDefinition,
    CoordinateDefinition,
    CoordinateSpringDefinition,
    JointDefinition,
    LigamentBundle,
    MuscleDefinition,
    OffsetFrame,
    OsimModelDefinition,
    OsimModelError,
    PathPointDefinition,
    PathWrapDefinition,
    TransformAxisDefinition,
    WrapObjectDefinition,
)
from kneetribo.physics.ligament import (
    DEFAULT_DAMPING_COEFFICIENT_N_S,
    DEFAULT_TRANSITION_STRAIN,
)

# --------------------------------------------------------------------------------------------
# XML helpers
# --------------------------------------------------------------------------------------------


def _where(element: ET.Element, context: str) -> str:
    name = element.get("name")
    return f"{context} <{element.tag}{f' name={name!r}' if name else ''}>"


def _text(element: ET.Element, tag: str, context: str, default: str | None = None) -> str:
    child = element.find(tag)
    if child is None or child.text is None or not child.text.strip():
        if default is not None:
            return default
        raise OsimModelError(f"{_where(element, context)} has no <{tag}>")
    return child.text.strip()


def _floats(element: ET.Element, tag: str, context: str, n: int | None = None,
            default: str | None = None) -> tuple[float, ...]:
    text = _text(element, tag, context, default)
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError as exc:
        raise OsimModelError(f"{_where(element, context)}: <{tag}> is not numeric: {text!r}") \
            from exc
    if n is not None and len(values) != n:
        raise OsimModelError(
            f"{_where(element, context)}: <{tag}> has {len(values)} values, expected {n}")
    return values


def _float(element: ET.Element, tag: str, context: str, default: str | None = None) -> float:
    return _floats(element, tag, context, 1, default)[0]


def _bool(element: ET.Element, tag: str, context: str, default: str | None = None) -> bool:
    text = _text(element, tag, context, default).lower()
    if text not in ("true", "false"):
        raise OsimModelError(f"{_where(element, context)}: <{tag}> is not a boolean: {text!r}")
    return text == "true"


def _required(element: ET.Element, path: str, context: str) -> ET.Element:
    child = element.find(path)
    if child is None:
        raise OsimModelError(f"{_where(element, context)} has no <{path}>")
    return child


def _body_of(frame: str, frame_bodies: Mapping[str, str], context: str) -> str:
    """Body a frame such as ``/bodyset/femur_r`` or ``/bodyset/femur_r/femur_implant`` is on."""
    parts = [p for p in frame.split("/") if p]
    if len(parts) >= 2 and parts[0] == "bodyset":
        return parts[1]
    if parts == ["ground"]:
        return "ground"
    if parts and parts[-1] in frame_bodies:
        return frame_bodies[parts[-1]]
    raise OsimModelError(f"{context}: cannot resolve the body of frame {frame!r}")


def _offset_frame(element: ET.Element, context: str) -> OffsetFrame:
    return OffsetFrame(
        name=element.get("name", ""),
        parent=_text(element, "socket_parent", context),
        translation_m=_floats(element, "translation", context, 3, "0 0 0"),
        orientation_rad=_floats(element, "orientation", context, 3, "0 0 0"),
    )


# --------------------------------------------------------------------------------------------
# reader
# --------------------------------------------------------------------------------------------


def _read_bodies(model: ET.Element, ctx: str):
    bodies, wraps, body_frames = [], [], {}
    bodyset = _required(model, "BodySet/objects", ctx)
    for b in bodyset.findall("Body"):
        name = b.get("name")
        if not name:
            raise OsimModelError(f"{ctx}: a <Body> has no name")
        where = f"{ctx} BodySet"
        inertia = _floats(b, "inertia", where, None, "0 0 0")
        if len(inertia) == 3:
            inertia = (*inertia, 0.0, 0.0, 0.0)
        elif len(inertia) != 6:
            raise OsimModelError(f"{_where(b, where)}: <inertia> needs 3 or 6 values")
        bodies.append(BodyDefinition(
            name=name,
            mass_kg=_float(b, "mass", where),
            mass_center_m=_floats(b, "mass_center", where, 3, "0 0 0"),
            inertia_kg_m2=inertia,
        ))
        for frame in b.iter("PhysicalOffsetFrame"):
            body_frames[frame.get("name", "")] = name
        for w in b.findall("WrapObjectSet/objects/*"):
            wraps.append(_read_wrap(w, name, f"{ctx} Body {name!r}"))
    return tuple(bodies), tuple(wraps), body_frames


def _read_wrap(w: ET.Element, body: str, ctx: str) -> WrapObjectDefinition:
    if w.tag == "WrapEllipsoid":
        dims = _floats(w, "dimensions", ctx, 3)
    elif w.tag == "WrapCylinder":
        dims = (_float(w, "radius", ctx), _float(w, "length", ctx))
    elif w.tag == "WrapSphere":
        dims = (_float(w, "radius", ctx),)
    elif w.tag == "WrapTorus":
        dims = (_float(w, "inner_radius", ctx), _float(w, "outer_radius", ctx))
    else:
        raise OsimModelError(f"{_where(w, ctx)}: unknown wrap object type")
    return WrapObjectDefinition(
        name=w.get("name", ""),
        wrap_type=w.tag,
        body=body,
        translation_m=_floats(w, "translation", ctx, 3, "0 0 0"),
        xyz_body_rotation_rad=_floats(w, "xyz_body_rotation", ctx, 3, "0 0 0"),
        quadrant=_text(w, "quadrant", ctx, "all"),
        active=_bool(w, "active", ctx, "true"),
        dimensions_m=dims,
    )


def _read_function(f: ET.Element) -> dict[str, tuple[float, ...]]:
    params = {}
    for c in f:
        if c.text and c.text.strip():
            try:
                params[c.tag] = tuple(float(v) for v in c.text.split())
            except ValueError:
                continue
    return params


def _read_joint(j: ET.Element, frame_bodies: dict[str, str], ctx: str) -> JointDefinition:
    name = j.get("name", "")
    where = f"{ctx} JointSet"
    frames = tuple(_offset_frame(f, f"{where} {name!r}")
                   for f in j.findall("frames/PhysicalOffsetFrame"))
    local = {f.name: f.parent for f in frames}

    def frame_body(frame: str) -> str:
        key = frame.split("/")[-1]
        if key in local:
            return _body_of(local[key], frame_bodies, _where(j, where))
        return _body_of(frame, frame_bodies, _where(j, where))

    parent = _text(j, "socket_parent_frame", where)
    child = _text(j, "socket_child_frame", where)
    coords = tuple(
        CoordinateDefinition(
            name=c.get("name", ""),
            joint=name,
            default_value=_float(c, "default_value", f"{where} {name!r}", "0"),
            range=_floats(c, "range", f"{where} {name!r}", 2),
            locked=_bool(c, "locked", f"{where} {name!r}", "false"),
            clamped=_bool(c, "clamped", f"{where} {name!r}", "true"),
            prescribed=_bool(c, "prescribed", f"{where} {name!r}", "false"),
        )
        for c in j.findall("coordinates/Coordinate")
    )
    axes = []
    for ta in j.findall("SpatialTransform/TransformAxis"):
        fn = [c for c in ta if c.tag not in ("coordinates", "axis")]
        axes.append(TransformAxisDefinition(
            name=ta.get("name", ""),
            coordinates=tuple((ta.findtext("coordinates") or "").split()),
            axis=_floats(ta, "axis", f"{where} {name!r}", 3),
            function_type=fn[0].tag if fn else "",
            function_parameters=_read_function(fn[0]) if fn else {},
        ))
    return JointDefinition(
        name=name, joint_type=j.tag, parent_frame=parent, child_frame=child,
        parent_body=frame_body(parent), child_body=frame_body(child), frames=frames,
        coordinates=coords, transform_axes=tuple(axes),
    )


def _read_ligament(lig: ET.Element, frame_bodies: dict[str, str], ctx: str) -> LigamentBundle:
    name = lig.get("name", "")
    where = f"{ctx} ForceSet"
    path = lig.find("GeometryPath")
    if path is None:
        path = lig.find("path")
    if path is None:
        raise OsimModelError(f"{_where(lig, where)} has no <GeometryPath>")
    pts_el = _required(path, "PathPointSet/objects", f"{where} {name!r}")
    points = []
    for p in pts_el:
        if p.tag != "PathPoint":
            raise OsimModelError(
                f"{where} {name!r}: path point <{p.tag}> is not a fixed PathPoint")
        frame = _text(p, "socket_parent_frame", f"{where} {name!r}")
        points.append(PathPointDefinition(
            name=p.get("name", ""),
            frame=frame,
            body=_body_of(frame, frame_bodies, f"{where} {name!r}"),
            location_m=_floats(p, "location", f"{where} {name!r}", 3),
        ))
    if len(points) < 2:
        raise OsimModelError(f"{_where(lig, where)} has fewer than 2 path points")
    wraps = []
    for pw in path.findall("PathWrapSet/objects/PathWrap"):
        rng = pw.findtext("range")
        wraps.append(PathWrapDefinition(
            wrap_object=_text(pw, "wrap_object", f"{where} {name!r}"),
            method=_text(pw, "method", f"{where} {name!r}", "hybrid"),
            range=tuple(int(v) for v in rng.split()) if rng and rng.strip() else None,
        ))
    has_t = lig.find("transition_strain") is not None
    has_c = lig.find("damping_coefficient") is not None
    return LigamentBundle(
        name=name,
        linear_stiffness_N=_float(lig, "linear_stiffness", where),
        slack_length_m=_float(lig, "slack_length", where),
        transition_strain=_float(lig, "transition_strain", where,
                                 repr(DEFAULT_TRANSITION_STRAIN)),
        damping_coefficient_N_s=_float(lig, "damping_coefficient", where,
                                       repr(DEFAULT_DAMPING_COEFFICIENT_N_S)),
        applies_force=_bool(lig, "appliesForce", where, "true"),
        path_points=tuple(points),
        path_wraps=tuple(wraps),
        transition_strain_from_file=has_t,
        damping_coefficient_from_file=has_c,
    )


def read_osim_model(path: str | Path) -> OsimModelDefinition:
    """Read bodies, joints, muscles, ligaments, wrap objects and contact elements of a model.

    Parameters
    ----------
    path : str or pathlib.Path
        An ``.osim`` file (OpenSim 4 format; DM.osim of the Grand Challenge).

    Returns
    -------
    OsimModelDefinition

    Raises
    ------
    OsimModelError
        If a required element is missing or malformed; the message names the element.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise OsimModelError(f"{path}: not valid XML ({exc})") from exc
    model = root.find("Model")
    if model is None:
        raise OsimModelError(f"{path}: no <Model> element under <{root.tag}>")
    ctx = f"{path.name}: <Model name={model.get('name')!r}>"
    bodies, wraps, frame_bodies = _read_bodies(model, ctx)

    joints = tuple(_read_joint(j, frame_bodies, ctx)
                   for j in _required(model, "JointSet/objects", ctx)
                   if j.tag in JOINT_CLASSES or j.tag.endswith("Joint"))

    forces = _required(model, "ForceSet/objects", ctx)
    muscles, ligaments, contact_forces, springs, others = [], [], [], [], []
    for f in forces:
        if f.tag in MUSCLE_CLASSES or f.tag.endswith("Muscle"):
            muscles.append(MuscleDefinition(
                name=f.get("name", ""), muscle_type=f.tag,
                max_isometric_force_N=_float(f, "max_isometric_force", f"{ctx} ForceSet")))
        elif f.tag == LIGAMENT_CLASS:
            ligaments.append(_read_ligament(f, frame_bodies, ctx))
        elif f.tag == "Smith2018ArticularContactForce":
            where = f"{ctx} ForceSet"
            lumped = f.findtext("use_lumped_contact_model")
            contact_forces.append(ContactForceDefinition(
                name=f.get("name", ""),
                casting_mesh=_text(f, "socket_casting_mesh", where),
                target_mesh=_text(f, "socket_target_mesh", where),
                min_proximity_m=_float(f, "min_proximity", where)
                if f.find("min_proximity") is not None else None,
                max_proximity_m=_float(f, "max_proximity", where)
                if f.find("max_proximity") is not None else None,
                elastic_foundation_formulation=f.findtext("elastic_foundation_formulation"),
                use_lumped_contact_model=None if lumped is None
                else lumped.strip().lower() == "true",
            ))
        elif f.tag == "SpringGeneralizedForce":
            where = f"{ctx} ForceSet"
            springs.append(CoordinateSpringDefinition(
                name=f.get("name", ""), coordinate=_text(f, "coordinate", where),
                stiffness=_float(f, "stiffness", where, "0"),
                rest_length=_float(f, "rest_length", where, "0"),
                viscosity=_float(f, "viscosity", where, "0")))
        else:
            others.append((f.tag, f.get("name", "")))

    meshes = []
    cgs = model.find("ContactGeometrySet/objects")
    frames_by_path = {}
    for b in model.findall("BodySet/objects/Body"):
        for fr in b.findall("components/PhysicalOffsetFrame"):
            frames_by_path[f"/bodyset/{b.get('name')}/{fr.get('name')}"] = _offset_frame(
                fr, f"{ctx} Body {b.get('name')!r}")
    for m in (cgs if cgs is not None else []):
        if m.tag != "Smith2018ContactMesh":
            continue
        where = f"{ctx} ContactGeometrySet"
        frame = _text(m, "socket_frame", where)
        meshes.append(ContactMeshDefinition(
            name=m.get("name", ""),
            frame=frame,
            body=_body_of(frame, frame_bodies, _where(m, where)),
            mesh_file=_text(m, "mesh_file", where),
            elastic_modulus_Pa=_float(m, "elastic_modulus", where),
            poissons_ratio=_float(m, "poissons_ratio", where),
            thickness_m=_float(m, "thickness", where),
            scale_factors=_floats(m, "scale_factors", where, 3, "1 1 1"),
            frame_definition=frames_by_path.get(frame),
        ))

    definition = OsimModelDefinition(
        path=path, name=model.get("name", ""), bodies=bodies, joints=joints,
        muscles=tuple(muscles), ligaments=tuple(ligaments), wrap_objects=wraps,
        contact_meshes=tuple(meshes), contact_forces=tuple(contact_forces),
        coordinate_springs=tuple(springs), other_forces=tuple(others),
    )
    known_wraps = {w.name for w in wraps}
    for lig in definition.ligaments:
        for w in lig.path_wraps:
            if w.wrap_object not in known_wraps:
                raise OsimModelError(
                    f"{ctx} ForceSet <{LIGAMENT_CLASS} name={lig.name!r}>: wrap object "
                    f"{w.wrap_object!r} is not defined in any body's WrapObjectSet")
    mesh_names = {f"/contactgeometryset/{m.name}" for m in meshes}
    for cf in definition.contact_forces:
        for sock in (cf.casting_mesh, cf.target_mesh):
            if sock not in mesh_names:
                raise OsimModelError(
                    f"{ctx} ForceSet <Smith2018ArticularContactForce name={cf.name!r}>: "
                    f"mesh {sock!r} is not a Smith2018ContactMesh of the ContactGeometrySet")
    return definition


