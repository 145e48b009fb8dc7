"""DM.osim scaled to another subject's static trial, the implant kept at its own size.

``kneetribo msk TRIAL --model DM.osim --static STATIC.trc`` gives a subject with a static trial
DM's musculature, ligaments and implant knee (issue 24, item 6). The ``dmscale`` step:

1. a copy of DM.osim that plain OpenSim 4.6 loads (contacts removed, ligaments kept), its 11
   secondary knee and patellofemoral coordinates locked at DM's defaults so that the marker
   placer cannot move the knee out of its implant pose (no ligament or contact acts in IK);
2. OpenSim's ScaleTool with marker-distance measurements on the static trial: DM.osim's
   anatomical markers (:data:`kneetribo.msk.markers.RAJAGOPAL_ALIASES` spells both labs'
   names) renamed to the trial's labels; the trial's cluster markers attached where they
   were in the static pose (:func:`kneetribo.msk.scaling.attach_cluster_markers`);
3. the implant restored to DM's size and place in its joint: the three implant frames
   (``femur_implant``, ``tibia_implant``, ``patella_implant``) are put back at DM's offsets
   from the knee and patellofemoral joint frames (the ScaleTool scaled their offsets from the
   body origins with the bones); the contact meshes and DM's two
   ``Smith2018ArticularContactForce`` elements are copied back from DM.osim unscaled.

What OpenSim's scaling does to the rest (read off the scaled model, docs/subject_model.md):
segment lengths, masses (to the subject's, preserving DM's distribution) and inertias
scale; every muscle's optimal fibre and tendon slack lengths scale with its path length,
its maximum isometric force stays DM's; each Blankevoort ligament's slack length scales
with its path length, so its strain at the scaled default pose is DM's.
"""

from __future__ import annotations

import copy
import json
import warnings
import xml.etree.ElementTree as ET
from functools import partial
from pathlib import Path

import numpy as np

from kneetribo.errors import InputError
from kneetribo.io.trc import read_trc, write_trc
from kneetribo.msk import opensim_tools as ot
from kneetribo.msk.cache import StepCache
from kneetribo.msk.markers import RAJAGOPAL_ALIASES, static_measurements, static_window

#: DM.osim's implant frames and the joint frame each is kept at DM's offset from:
#: (joint, parent or child side of that joint).
IMPLANT_FRAMES = {"femur_implant": ("knee_r", "parent"),
                  "tibia_implant": ("knee_r", "child"),
                  "patella_implant": ("pf_r", "child")}
#: A model marker whose distance from its body origin differs from its mirrored partner's by
#: more than this is not used to scale [m] (DM.osim's R_Knee_Medial sits 1.2 m from the femur
#: origin, its left partner 0.41 m).
MIRROR_TOLERANCE_M = 0.05
#: The coordinates locked while the markers are placed (DM's secondary knee coordinates).
LOCKED_FOR_PLACEMENT = ("knee_add_r", "knee_rot_r", "knee_tx_r", "knee_ty_r", "knee_tz_r",
                        "pf_flex_r", "pf_rot_r", "pf_tilt_r", "pf_tx_r", "pf_ty_r", "pf_tz_r")


def _mirror(name: str, names) -> str | None:
    """The marker of the other side with the same label (either lab's spelling)."""
    for a, b in (("R_", "L_"), ("L_", "R_"), ("R.", "L."), ("L.", "R.")):
        if name.startswith(a) and b + name[len(a):] in names:
            return b + name[len(a):]
    special = {"RankleMedial": "L_Ankle_Medial", "L_Ankle_Medial": "RankleMedial"}
    return special.get(name) if special.get(name) in names else None


def implausible_markers(markers: dict[str, tuple[str, np.ndarray]]) -> list[str]:
    """Markers whose body-frame distance differs from their mirrored partner's by more
    than :data:`MIRROR_TOLERANCE_M` (both of the pair are returned: which is wrong is not
    known)."""
    out = []
    for name, (_, location) in markers.items():
        partner = _mirror(name, markers)
        if partner is None:
            continue
        if abs(np.linalg.norm(location) - np.linalg.norm(markers[partner][1])) > MIRROR_TOLERANCE_M:
            out.append(name)
    return sorted(out)


def anatomical_markers_on(model: Path, labels: set[str]) -> tuple[dict, list[str]]:
    """The model's anatomical markers renamed to the trial's labels, and those left out.

    The model's marker for an anatomical landmark is the one named as in Rajagopal 2016 or,
    failing that, any lab spelling of it (DM.osim: ``R_Asis``, ``R_Knee_Lateral``, …).
    """
    on_model = ot.model_markers(model)
    dropped = implausible_markers(on_model)
    out = {}
    for rajagopal, aliases in RAJAGOPAL_ALIASES.items():
        label = next((a for a in aliases if a in labels), None)
        source = rajagopal if rajagopal in on_model else next(
            (a for a in aliases if a in on_model), None)
        if label is None or source is None or label in out or source in dropped:
            continue
        out[label] = on_model[source]
    return out, dropped


def _lock(path: Path, target: Path, names, locked: bool) -> None:
    tree = ET.parse(path)
    for coordinate in tree.getroot().iter("Coordinate"):
        if coordinate.get("name") in names:
            element = coordinate.find("locked")
            if element is None:
                element = ET.SubElement(coordinate, "locked")
            element.text = "true" if locked else "false"
    tree.write(target, encoding="UTF-8", xml_declaration=True)


def _offset_frames(root) -> dict[str, ET.Element]:
    return {f.get("name"): f for f in root.iter("PhysicalOffsetFrame")}


def _joint_frame(root, joint: str, side: str) -> ET.Element:
    """The parent or child ``PhysicalOffsetFrame`` of ``joint`` (its first or second frame)."""
    for element in root.iter():
        if element.get("name") == joint and element.find("frames") is not None:
            frames = element.find("frames").findall("PhysicalOffsetFrame")
            return frames[0 if side == "parent" else 1]
    raise InputError(f"the model has no joint {joint} with its two frames")


def _vector(element: ET.Element, tag: str) -> np.ndarray:
    return np.array([float(x) for x in element.find(tag).text.split()])


def restore_implant(dm_path: Path, scaled: Path, target: Path) -> dict[str, list[float]]:
    """Write ``scaled`` with DM's implant frames back at their offsets from the joint frames
    and DM.osim's contact meshes and contact forces copied back (see the module).

    Returns the implant frames' translations in the scaled model [m].
    """
    dm = ET.parse(dm_path).getroot()
    tree = ET.parse(scaled)
    root = tree.getroot()
    dm_frames, frames = _offset_frames(dm), _offset_frames(root)
    placed = {}
    for name, (joint, side) in IMPLANT_FRAMES.items():
        if name not in dm_frames or name not in frames:
            raise InputError(f"{dm_path}: no implant frame {name}")
        # the implant frame and the joint frame are both offsets in the same body
        offset = _vector(dm_frames[name], "translation") - _vector(
            _joint_frame(dm, joint, side), "translation")
        position = _vector(_joint_frame(root, joint, side), "translation") + offset
        frames[name].find("translation").text = " ".join(f"{x:.17g}" for x in position)
        placed[name] = position.tolist()
    for tag in ("ContactGeometrySet", "ForceSet"):
        source = dm.find(f".//{tag}/objects")
        destination = root.find(f".//{tag}/objects")
        if destination is None:
            destination = ET.SubElement(root.find(f".//{tag}"), "objects")
        for element in source:
            if element.tag.startswith("Smith2018"):
                destination.append(copy.deepcopy(element))
    tree.write(target, encoding="UTF-8", xml_declaration=True)
    return placed


def _scale_dm(folder: Path, *, dm_path: Path, static_trc: Path, mass_kg: float,
              height_m: float | None, labels: list[str]) -> dict:
    from kneetribo.msk.knee.model import write_stripped_model
    from kneetribo.msk.knee.subject_model import drop_display_meshes
    from kneetribo.msk.scale_tool import scale_and_place
    from kneetribo.msk.scaling import attach_cluster_markers

    loadable = write_stripped_model(dm_path, folder, keep_ligaments=True, name="dm_loadable.osim")
    drop_display_meshes(loadable)
    _lock(loadable, folder / "dm_locked.osim", LOCKED_FOR_PLACEMENT, True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        static = read_trc(static_trc)
    write_trc(folder / "static_clean.trc", static)
    anatomical, dropped = anatomical_markers_on(folder / "dm_locked.osim",
                                                set(static.marker_names))
    if len(anatomical) < 6:
        raise InputError(f"{static_trc}: only {len(anatomical)} of its markers are anatomical "
                         f"landmarks that {dm_path} carries ({', '.join(sorted(anatomical))}); "
                         "cannot scale it")
    ot.write_marker_set(folder / "anatomical_markers.xml", anatomical)
    window = static_window(static)
    measurements = static_measurements(set(anatomical))
    scale_and_place(folder, generic_model=folder / "dm_locked.osim",
                    marker_set=folder / "anatomical_markers.xml", mass_kg=mass_kg,
                    height_m=height_m, manual_scales=None, measurements=measurements,
                    static_trc=folder / "static_clean.trc", static_time_range=window,
                    marker_weights={name: 1.0 for name in anatomical})
    attached = attach_cluster_markers(folder / "scaled.osim", folder / "placed.osim", static,
                                      window, folder / "static_pose.mot", labels)
    _lock(folder / "placed.osim", folder / "unlocked.osim", LOCKED_FOR_PLACEMENT, False)
    implant = restore_implant(dm_path, folder / "unlocked.osim", folder / "subject_dm.osim")
    factors = {s.findtext("segment"): float(s.findtext("scales").split()[0])
               for s in ET.parse(folder / "scale_factors.xml").getroot().iter("Scale")}
    info = {"anatomical": sorted(anatomical), "markers_not_used": dropped,
            "attached": attached, "static_window_s": list(window),
            "scale_factors": {b: f for b, f in factors.items() if not b.endswith("_offset")},
            "implant_frames_m": implant}
    (folder / "dmscale.json").write_text(json.dumps(info, indent=1))
    return info


def scale_subject_model(cache: StepCache, dm_path: Path, static_trc: Path, *, mass_kg: float,
                        height_m: float | None, labels: list[str], progress) -> Path:
    """The ``dmscale`` step: DM.osim scaled to ``static_trc`` (see the module); returns the
    scaled model (``subject_dm.osim``, with DM's contact elements, as DM.osim itself)."""
    key = {"model": dm_path, "static": static_trc, "mass": mass_kg, "height": height_m,
           "labels": sorted(labels), "implant_frames": sorted(IMPLANT_FRAMES)}
    step = cache.run("dmscale", key, partial(_scale_dm, dm_path=dm_path, static_trc=static_trc,
                                             mass_kg=mass_kg, height_m=height_m,
                                             labels=labels))
    info = step.info or {}
    factors = info.get("scale_factors", {})
    progress(f"{dm_path.name} scaled to {static_trc.name}: femur_r "
             f"{factors.get('femur_r', float('nan')):.3f}, tibia_r "
             f"{factors.get('tibia_r', float('nan')):.3f}; markers not used: "
             f"{', '.join(info.get('markers_not_used', [])) or 'none'}")
    return step.folder / "subject_dm.osim"
