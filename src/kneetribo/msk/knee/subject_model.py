"""Stage 1 on the subject's own model (DM.osim): IK, ID and the knee-and-muscle solve.

Route (``kneetribo msk TRIAL --model DM.osim``, study key ``[msk] model``):

1. ``dmmodel`` (cached): three loadable copies of DM.osim written by
   :func:`write_models` — with ligaments (the knee solve), without ligaments (inverse
   dynamics: the ligaments and contacts are balanced in the solve, not in ID) and the IK model,
   in which the 11 secondary coordinates follow knee flexion along DM's *passive*
   equilibrium (muscles at minimum activation plus passive force, ligaments, both contacts),
   solved every 5° of flexion and imposed as ``CoordinateCouplerConstraint`` splines — as
   COMAK's IK does;
2. ``ik``: OpenSim's InverseKinematicsTool with DM.osim's own markers (no scaling, no
   registration of one knee onto another);
3. ``grf``, ``id``: the measured plates and OpenSim's InverseDynamicsTool on the ligament-free
   copy (all 52 coordinates, 6 Hz);
4. ``kneemuscle`` (cached per cycle): on the cycle's 101 points, the muscles (44), reserves
   on the primary coordinates and the 11 secondary coordinates solved together per frame
   (:func:`kneetribo.solvers.muscle_knee.solve_frame` on
   :class:`kneetribo.msk.knee.implant_knee.ImplantKnee`), warm-started from the previous
   frame; every frame is kept, a non-converged one flagged with its reason and residuals.

The cycle files carry what stage 2 needs (the ``contact_*`` variables of the tibiofemoral
contact per compartment, CoPs and the CoP-path surface velocities) and, per frame, the
patellofemoral contact force, every muscle's force and activation, every ligament's force and
the residuals.
"""

from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from kneetribo.io.sto import read_sto
from kneetribo.msk.cache import StepCache
from kneetribo.msk.knee.contact_split import ContactSplitCycle
from kneetribo.msk.knee.implant_knee import DM_SECONDARY, ImplantKnee
from kneetribo.solvers.muscle_knee import (
    MuscleKneeSettings,
    solve_frame,
    solve_secondary,
)

#: Flexion angles of the passive equilibrium that the IK couplers follow [deg].
COUPLER_FLEXION_DEG = tuple(range(-10, 121, 5))
#: Muscle activation of the passive equilibrium (the solve's lower bound).
PASSIVE_ACTIVATION = 0.01
#: A frame whose warm-started solve ends with a scaled residual (residual / tolerance) above
#: this is solved again from the IK pose (a start that led the linearisation astray).
RETRY_ABOVE = 50.0
#: Frames per cycle (the cycle files' 0, 1, ..., 100 %).
CYCLE_POINTS = 101


def _passive_sweep(knee: ImplantKnee, flexion_deg, progress) -> dict:
    """Secondary coordinates along flexion, each angle from the previous one (start: DM's
    default pose at 0°, then outwards to both ends)."""
    settings = MuscleKneeSettings(max_iterations=60)
    order = sorted(flexion_deg, key=lambda f: (abs(f), f))
    q = np.array([knee.defaults[c] for c in knee.secondary])
    start = {}
    out = {}
    for f in order:
        neighbour = f - 5 if f > 0 else f + 5
        q0 = start.get(neighbour, q)
        knee.set_pose({"knee_flex_r": float(np.radians(f))})
        ms = knee.muscle_state()
        force = PASSIVE_ACTIVATION * ms.active_capacity_N + ms.passive_force_N
        q, res, ok, it, lin = solve_secondary(
            knee.linearize, muscle_force_N=force, external_gf=np.zeros(len(knee.coordinates)),
            q0=q0, rotational=knee.rotational, settings=settings)
        start[f] = q
        out[f] = {"q": q.tolist(), "converged": bool(ok), "iterations": it,
                  "max_residual": float(np.abs(res).max()),
                  "tf_contact_N": float(lin.contact["knee_contact"]["total"].force_magnitude_N),
                  "pf_contact_N": float(lin.contact["pf_contact"]["total"].force_magnitude_N)}
        progress(f"passive knee {f:+4d}°: {'ok' if ok else 'NOT converged'} in {it} "
                 f"iterations, contact TF {out[f]['tf_contact_N']:.0f} N, "
                 f"PF {out[f]['pf_contact_N']:.0f} N")
    return {f: out[f] for f in sorted(out)}


def _add_couplers(source: Path, target: Path, sweep: dict) -> None:
    """Copy ``source`` with one CoordinateCouplerConstraint per secondary coordinate
    (a natural cubic spline of the passive sweep over ``knee_flex_r``)."""
    import opensim as osim

    model = osim.Model(str(source))
    flex = np.radians(np.array(sorted(sweep), dtype=float))
    values = np.array([sweep[f]["q"] for f in sorted(sweep)])
    for j, name in enumerate(DM_SECONDARY):
        spline = osim.SimmSpline()
        for x, y in zip(flex, values[:, j], strict=True):
            spline.addPoint(float(x), float(y))
        c = osim.CoordinateCouplerConstraint()
        c.setName(f"passive_{name}")
        names = osim.ArrayStr()
        names.append("knee_flex_r")
        c.setIndependentCoordinateNames(names)
        c.setDependentCoordinateName(name)
        c.setFunction(spline)
        model.addConstraint(c)
    # the splines may ask for values outside a coordinate's range at the ends of the sweep;
    # a clamped coordinate would then make the coupled pose unassemblable
    for name in ("knee_flex_r", *DM_SECONDARY):
        model.updCoordinateSet().get(name).set_clamped(False)
    model.finalizeConnections()
    model.printToXML(str(target))


def drop_display_meshes(path: Path) -> None:
    """Remove the display ``Mesh`` geometry (its files are not in the data; OpenSim would
    print one warning per missing file, ~300 lines, on every load)."""
    tree = ET.parse(path)
    for parent in tree.getroot().iter():
        for child in list(parent):
            if child.tag == "Mesh":
                parent.remove(child)
    tree.write(path, encoding="UTF-8", xml_declaration=True)


def write_models(folder: Path, *, dm_path: Path, data_dir: Path,
                 progress: Callable[[str], None]) -> dict:
    """The ``dmmodel`` step: ligament, ID and IK copies of DM.osim (see the module)."""
    from kneetribo.msk.knee.model import write_stripped_model

    lig = write_stripped_model(dm_path, folder, keep_ligaments=True, name="dm_ligaments.osim")
    write_stripped_model(dm_path, folder, keep_ligaments=False, name="dm_id.osim")
    for path in (lig, folder / "dm_id.osim"):
        drop_display_meshes(path)
    knee = ImplantKnee.from_dm(data_dir, folder, model=lig, dm_path=dm_path)
    sweep = _passive_sweep(knee, COUPLER_FLEXION_DEG, progress)
    _add_couplers(folder / "dm_id.osim", folder / "dm_ik.osim", sweep)
    (folder / "passive_sweep.json").write_text(json.dumps(
        {"coordinates": list(DM_SECONDARY), "sweep": sweep}, indent=1))
    return {"passive_sweep_converged": all(v["converged"] for v in sweep.values())}


@dataclass(frozen=True)
class DmModels:
    ligaments: Path
    inverse_dynamics: Path
    inverse_kinematics: Path
    folder: Path


def prepare_models(cache: StepCache, dm_path: Path, data_dir: Path, progress) -> DmModels:
    from kneetribo.msk.knee.implant_knee import DM_IMPLANT_MESHES

    implant = data_dir / "grand-challenge-dm" / "implant"
    key = {"model": dm_path, "flexion_deg": list(COUPLER_FLEXION_DEG),
           "meshes": [implant / m for m in DM_IMPLANT_MESHES],
           "passive_activation": PASSIVE_ACTIVATION}
    step = cache.run("dmmodel", key, partial(write_models, dm_path=dm_path,
                                              data_dir=data_dir, progress=progress))
    f = step.folder
    return DmModels(f / "dm_ligaments.osim", f / "dm_id.osim", f / "dm_ik.osim", f)


# ------------------------------------------------------------------------ per-frame inputs
def _lowpass(t, x, cutoff_hz):
    from scipy.signal import butter, filtfilt

    fs = 1.0 / np.median(np.diff(t))
    if cutoff_hz is None or cutoff_hz >= fs / 2:
        return x
    b, a = butter(4, cutoff_hz / (fs / 2))
    return filtfilt(b, a, x, axis=0)


def frame_inputs(motion_path: Path, id_path: Path, cycle, coordinates, cutoff_hz, *,
                 translational):
    """Coordinates, speeds and ID generalized forces on the cycle's 101 points
    (``translational``: the names of the model's translational coordinates, in m in the
    motion file; the others are converted from degrees when the file says so)."""
    motion = read_sto(motion_path)
    ident = read_sto(id_path)
    t = motion.time_s
    names = [n for n in motion.labels if n != "time"]
    q = np.column_stack([motion.column(n) for n in names])
    if motion.in_degrees:
        rot = np.array([n not in translational for n in names])
        q[:, rot] = np.radians(q[:, rot])
    q = _lowpass(t, q, cutoff_hz)
    u = np.gradient(q, t, axis=0)
    times = np.linspace(cycle[0], cycle[1], CYCLE_POINTS)
    qi = np.column_stack([np.interp(times, t, q[:, j]) for j in range(len(names))])
    ui = np.column_stack([np.interp(times, t, u[:, j]) for j in range(len(names))])
    labels = {}
    for c in coordinates:
        for suffix in ("_moment", "_force"):
            if f"{c}{suffix}" in ident.labels:
                labels[c] = f"{c}{suffix}"
    missing = [c for c in coordinates if c not in labels]
    if missing:
        raise ValueError(f"{id_path}: no generalized force for {missing}")
    gf = np.column_stack([np.interp(times, ident.time_s, ident.column(labels[c]))
                          for c in coordinates])
    return times, names, qi, ui, gf


def solve_cycle(knee: ImplantKnee, times, names, q, u, id_gf, settings: MuscleKneeSettings,
                progress: Callable[[str], None] = lambda s: None) -> dict:
    """The knee-and-muscle solve on every frame; arrays per frame (see the module)."""
    n = len(times)
    out = {k: [] for k in ("q_secondary", "activation", "muscle_force_N", "reserve_gf",
                           "residual", "iterations", "converged", "reason", "seconds",
                           "ligament_force_N", "pf_force_N", "tf", "tf_pose")}
    q_prev = None
    a_prev = None
    for i in range(n):
        start = time.perf_counter()
        values = dict(zip(names, q[i], strict=True))
        speeds = dict(zip(names, u[i], strict=True))
        knee.set_pose(values, speeds)
        ms = knee.muscle_state()
        q_ik = np.array([values[c] for c in knee.secondary])
        solve = partial(solve_frame, knee.linearize, capacity_N=ms.active_capacity_N,
                        passive_N=ms.passive_force_N, volume_m3=ms.volume_m3,
                        inverse_dynamics_gf=id_gf[i], rotational=knee.rotational,
                        settings=settings)
        sol = solve(q0=q_ik if q_prev is None else q_prev, initial_activation=a_prev)
        if not sol.converged and q_prev is not None and min(sol.history) > RETRY_ABOVE:
            # retry from the IK pose (the passive path): a warm start next to a sharp change
            # of the contact can lead the linearisation astray
            retry = solve(q0=q_ik)
            if retry.converged or min(retry.history) < min(sol.history):
                sol = retry
        if sol.converged:
            q_prev, a_prev = sol.q_secondary, sol.activation
        lin = sol.linearization
        out["q_secondary"].append(sol.q_secondary)
        out["activation"].append(sol.activation)
        out["muscle_force_N"].append(sol.muscle_force_N)
        out["reserve_gf"].append(sol.reserve_gf)
        out["residual"].append(sol.residual)
        out["iterations"].append(sol.iterations)
        out["converged"].append(sol.converged)
        out["reason"].append(sol.reason)
        out["ligament_force_N"].append(lin.ligament_force_N)
        out["pf_force_N"].append(lin.contact["pf_contact"]["total"].force_magnitude_N)
        out["tf"].append(lin.contact["knee_contact"])
        out["tf_pose"].append(lin.pair_pose["knee_contact"])
        out["seconds"].append(time.perf_counter() - start)
        progress(f"frame {i + 1}/{n}: {sol.reason} in {sol.iterations} it, "
                 f"TF {lin.contact['knee_contact']['total'].force_magnitude_N:.0f} N, "
                 f"PF {out['pf_force_N'][-1]:.0f} N, {out['seconds'][-1]:.2f} s")
    out["work"] = dict(knee.work)
    return out


# ------------------------------------------------------------------------ cycle results
def ligament_groups(names) -> dict[str, list[int]]:
    """Bundle indices per ligament (``PT1`` … ``PT30`` → ``PT``)."""
    groups: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        groups.setdefault(n.rstrip("0123456789"), []).append(i)
    return groups


def cycle_contact_split(knee: ImplantKnee, times, flexion, out: dict,
                        tf_names) -> ContactSplitCycle:
    """The tibiofemoral part of a solved cycle as the contact split's record (so stage 2,
    the CoP-path velocities and the fluoroscopy comparison read it as they read that)."""
    n = len(times)
    rot_ti, p_ti = knee.frame_offset(knee.pairs[0].target_frame, "/bodyset/tibia_r")
    anterior = rot_ti.T @ np.array([1.0, 0.0, 0.0])
    comps = ("medial", "lateral", "total")
    force = {c: np.array([tf[c].force_N for tf in out["tf"]]) for c in comps}
    cop = {c: np.array([tf[c].centre_of_pressure_m for tf in out["tf"]]) for c in comps}
    poses = out["tf_pose"]
    rot = np.array([r for r, _ in poses])
    trans = np.array([p for _, p in poses])
    cop_f = {c: np.einsum("nij,nj->ni", rot, cop[c]) + trans for c in comps}
    # reaction of the femur on the tibia (contact only), tibia frame, about its origin
    f_t = force["total"] @ rot_ti.T
    m_i = np.array([tf["total"].moment_Nm for tf in out["tf"]])
    m_t = m_i @ rot_ti.T + np.cross(p_ti, f_t)
    res = np.array(out["residual"])
    rot_eq = knee.rotational
    q = np.array(out["q_secondary"])
    idx = [knee.secondary.index(c) for c in tf_names]
    nan = np.full((n, 3), np.nan)
    return ContactSplitCycle(
        time_s=np.asarray(times), flexion_rad=np.asarray(flexion), frames=np.arange(n),
        reaction_force_N=f_t, reaction_moment_Nm=m_t, applied_force_N=nan,
        applied_moment_Nm=nan, force_N=force, cop_insert_m=cop, cop_femur_m=cop_f,
        cop_ap_m={c: cop[c] @ anterior for c in comps},
        cop_ml_m={c: cop[c][:, 2] for c in comps},
        contact_area_m2={c: np.array([tf[c].contact_area_m2 for tf in out["tf"]])
                         for c in comps},
        peak_pressure_Pa={c: np.array([tf[c].peak_pressure_Pa for tf in out["tf"]])
                          for c in comps},
        secondary_names=tuple(tf_names), secondary=q[:, idx], implant_rotation=rot,
        implant_translation_m=trans,
        ligament_force_total_N=np.array(out["ligament_force_N"]).sum(axis=1),
        force_residual_N=np.abs(res[:, ~rot_eq]).max(axis=1),
        moment_residual_Nm=np.abs(res[:, rot_eq]).max(axis=1),
        converged=np.array(out["converged"], dtype=bool), status=tuple(out["reason"]),
        iterations=np.array(out["iterations"]), time_per_frame_s=np.array(out["seconds"]),
        anterior_in_insert=anterior, source="knee-and-muscle solve on the subject's model")


__all__ = ["COUPLER_FLEXION_DEG", "DmModels", "frame_inputs", "prepare_models",
           "solve_cycle", "write_models"]
