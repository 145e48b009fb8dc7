"""Benchmark of the elastic-foundation contact: the DM implant, and a naive all-pairs baseline.

Run ``python benchmarks/speed/contact.py [--json] [--calls N]``. Everything is timed in this one
process, so the ratio against the brute-force reference (every target ray against every
casting triangle, :func:`kneetribo.physics.ray_casting.reference_depths_m`) is
meaningful on a loaded machine; absolute times are not. BLAS threads are pinned to one.

Placement of the DM femoral component on the insert (both in their own implant frames, whose
axes agree: x anterior-posterior, y superior, z medial-lateral, +z medial for this right
knee): pose A lowers it with the identity rotation until the deepest insert face overlaps by
``--depth`` (0.3 mm); pose B also rolls it about the anterior-posterior (x) axis through the
femoral frame origin until the medial and lateral peak overlaps are both ``--depth``; pose C
also slides it in x and z until the contact force is vertical; pose D is load-controlled: a
vertical ``--load`` (2000 N) through the femoral frame origin, solved by Newton iterations
with the analytic contact Jacobian (warm-started ray casting).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")


def _rot_x(angle_rad):
    import numpy as np

    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _best_time(fn, calls):
    """(best wall time, median wall time, mean CPU time of this process) per call [s]."""
    fn()  # warm-up (builds the search grid cache)
    c0 = time.process_time()
    times = harness.best_of(calls, fn).times_s
    cpu = (time.process_time() - c0) / calls
    return min(times), sorted(times)[len(times) // 2], cpu


def _grid_mesh(half_m, spacing_m, height, up, rc):
    import numpy as np

    n = int(round(2 * half_m / spacing_m))
    x = np.linspace(-half_m, half_m, n + 1)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    vertices = np.column_stack([xx.ravel(), yy.ravel(), height(xx, yy).ravel()])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:]
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d.ravel()])])
    return rc.ContactMesh.from_arrays(vertices, faces if up else faces[:, ::-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_json_flag(parser)
    parser.add_argument("--calls", type=int, default=20, help="timed calls per case")
    parser.add_argument("--depth", type=float, default=3e-4, help="peak overlap [m]")
    parser.add_argument("--load", type=float, default=2000.0, help="pose D load [N]")
    args = parser.parse_args(argv)

    import numpy as np

    from kneetribo.data import example_file
    from kneetribo.io.contact_mesh import read_contact_mesh
    from kneetribo.physics import elastic_foundation as ef
    from kneetribo.physics import ray_casting as rc

    out: dict[str, object] = {}
    # --- naive baseline on a small synthetic pair: sphere R = 30 mm on a flat patch ----
    radius = 0.03
    patch = _grid_mesh(0.005, 0.0004, lambda x, y: 0 * x, True, rc)
    cap = _grid_mesh(
        0.0058, 0.0004, lambda x, y: radius - np.sqrt(radius**2 - x**2 - y**2), False, rc
    )
    pose = (np.eye(3), np.array([0.0, 0.0, -args.depth]))
    fast = ef.contact_pressures(patch, cap, *pose)
    slow = rc.reference_depths_m(patch, cap, *pose)
    t_fast, _, cpu_fast = _best_time(lambda: ef.contact_pressures(patch, cap, *pose), args.calls)
    t_slow, _, cpu_slow = _best_time(lambda: rc.reference_depths_m(patch, cap, *pose), 3)
    out["baseline_target_faces"] = patch.n_faces
    out["baseline_casting_faces"] = cap.n_faces
    out["baseline_max_depth_difference_m"] = float(np.abs(fast.depth_m - slow).max())
    out["baseline_all_pairs_s"] = t_slow
    out["baseline_tree_s"] = t_fast
    out["baseline_speedup"] = t_slow / t_fast
    out["baseline_speedup_cpu"] = cpu_slow / cpu_fast

    # --- the DM implant ---------------------------------------------------------------
    implant = "grand-challenge-dm/implant/"
    layer = dict(thickness_m=0.005, youngs_modulus_Pa=463e6, poisson_ratio=0.46)
    insert = read_contact_mesh(example_file(implant + "tibial_insert_contact.stl"), **layer)
    femur = read_contact_mesh(example_file(implant + "femoral_component_contact.stl"), **layer)
    masks = ef.compartment_masks(insert)  # +z medial
    out["dm_insert_faces"] = insert.n_faces
    out["dm_femur_faces"] = femur.n_faces

    def peaks(rot, ty):
        fp = ef.contact_pressures(insert, femur, rot, [0.0, ty, 0.0])
        d = fp.depth_m
        return d[masks["medial"]].max(), d[masks["lateral"]].max(), fp

    # pose A: identity rotation, bisection on the height
    lo, hi = 0.035, 0.05
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if max(peaks(np.eye(3), mid)[:2]) > args.depth else (lo, mid)
    ty_a = 0.5 * (lo + hi)
    # pose B: Newton (finite differences) on height and roll for equal peaks
    x = np.array([ty_a, 0.0])
    for _ in range(12):
        res = np.array(peaks(_rot_x(x[1]), x[0])[:2]) - args.depth
        if np.abs(res).max() < 1e-3 * args.depth:
            break
        jac = np.empty((2, 2))
        for j, step in enumerate((1e-5, 1e-4)):
            xp = x.copy()
            xp[j] += step
            jac[:, j] = (np.array(peaks(_rot_x(xp[1]), xp[0])[:2]) - args.depth - res) / step
        x = x - np.linalg.solve(jac, res)
    ty_b, roll_b = x

    # pose C ("seated"): also slide in x and z until the contact force has no anterior-posterior
    # and medial-lateral component (a purely vertical load through the femoral component)
    def residual_c(x):
        trans = np.array([x[0], x[1], x[2]])
        fp = ef.contact_pressures(insert, femur, _rot_x(x[3]), trans)
        f = ef.contact_load(insert, fp).force_N
        d = fp.depth_m
        fn = np.linalg.norm(f)
        return np.array(
            [
                f[0] / fn,
                f[2] / fn,
                d[masks["medial"]].max() / args.depth - 1,
                d[masks["lateral"]].max() / args.depth - 1,
            ]
        )

    x = np.array([0.0, ty_b, 0.0, roll_b])
    steps = np.array([1e-5, 1e-5, 1e-5, 1e-4])
    iteration = 0
    for iteration in range(30):  # noqa: B007 (reported below)
        res = residual_c(x)
        if np.abs(res).max() < 1e-3:
            break
        jac = np.column_stack(
            [(residual_c(x + steps[j] * np.eye(4)[j]) - res) / steps[j] for j in range(4)]
        )
        dx = np.linalg.lstsq(jac, -res, rcond=None)[0]
        limit = np.array([5e-4, 1e-4, 5e-4, 2e-3])  # m and rad per iteration
        x = x + dx * min(1.0, float(np.min(limit / np.maximum(np.abs(dx), 1e-300))))
    out["pose_C_iterations"] = iteration
    out["pose_C_residual"] = [round(float(v), 5) for v in residual_c(x)]
    out["pose_C_translation_mm"] = [round(float(v) * 1e3, 3) for v in x[:3]]
    out["pose_C_roll_about_x_deg"] = round(float(np.degrees(x[3])), 3)
    poses = {"A": (np.eye(3), ty_a), "B": (_rot_x(roll_b), ty_b), "C": (_rot_x(x[3]), x[:3])}
    out["pose_A_translation_y_m"] = ty_a
    out["pose_B_translation_y_m"] = ty_b
    out["pose_B_roll_about_x_deg"] = round(float(np.degrees(roll_b)), 3)

    materials = {
        "E463MPa_h5mm": layer,
        "DMosim_lumped_E46.3MPa_h10mm": dict(
            thickness_m=0.010, youngs_modulus_Pa=46.3e6, poisson_ratio=0.46
        ),
    }
    for name, (rot, ty) in poses.items():
        trans = np.array([0.0, ty, 0.0]) if np.ndim(ty) == 0 else np.asarray(ty)
        for mat_name, mat in materials.items():
            target = insert.with_layer(**mat)
            fp = ef.contact_pressures(target, femur, rot, trans)
            loads = ef.contact_loads(target, fp, masks)
            for region, load in loads.items():
                key = f"pose_{name}_{mat_name}_{region}"
                out[key + "_force_N"] = [round(float(v), 2) for v in load.force_N]
                out[key + "_cop_mm"] = [round(float(v) * 1e3, 2) for v in load.centre_of_pressure_m]
                out[key + "_area_mm2"] = round(load.contact_area_m2 * 1e6, 2)
                out[key + "_peak_pressure_MPa"] = round(load.peak_pressure_Pa / 1e6, 3)
        fp = ef.contact_pressures(insert, femur, rot, trans)
        out[f"pose_{name}_faces_in_contact"] = int(fp.in_contact.sum())
        out[f"pose_{name}_retested_rays"] = fp.n_retested_rays
        best, median, cpu = _best_time(
            lambda r=rot, t=trans: ef.contact_pressures(insert, femur, r, t), args.calls
        )
        out[f"pose_{name}_time_per_call_ms"] = round(best * 1e3, 2)
        out[f"pose_{name}_median_time_per_call_ms"] = round(median * 1e3, 2)
        out[f"pose_{name}_cpu_time_per_call_ms"] = round(cpu * 1e3, 2)
        # warm start from a nearby pose (10 µm in x, y, z and 0.05° of roll away), as in a
        # solver iteration or a time step: previous hit triangles are tested first
        prev = ef.contact_pressures(
            insert, femur, _rot_x(np.radians(0.05)) @ rot, trans + 1e-5, max_depth_m=0.002
        )
        warm = ef.contact_pressures(insert, femur, rot, trans, previous=prev)
        out[f"pose_{name}_warm_identical"] = bool(np.array_equal(warm.depth_m, fp.depth_m))
        out[f"pose_{name}_warm_retested_rays"] = warm.n_retested_rays
        best, _, cpu = _best_time(
            lambda r=rot, t=trans, p=prev: ef.contact_pressures(insert, femur, r, t, previous=p),
            args.calls,
        )
        out[f"pose_{name}_warm_time_per_call_ms"] = round(best * 1e3, 2)
        out[f"pose_{name}_warm_cpu_time_per_call_ms"] = round(cpu * 1e3, 2)
        # subset: only the faces near the contact patch (its bounding box + 3 mm)
        cont = insert.centres_m[fp.in_contact]
        lo, hi = cont.min(axis=0) - 0.003, cont.max(axis=0) + 0.003
        near = ((insert.centres_m > lo) & (insert.centres_m < hi)).all(axis=1)
        sub = ef.contact_pressures(insert, femur, rot, trans, faces=near)
        out[f"pose_{name}_subset_faces"] = int(near.sum())
        out[f"pose_{name}_subset_identical"] = bool(np.array_equal(sub.depth_m, fp.depth_m))
        best, _, cpu = _best_time(
            lambda r=rot, t=trans, m=near: ef.contact_pressures(insert, femur, r, t, faces=m),
            args.calls,
        )
        out[f"pose_{name}_subset_time_per_call_ms"] = round(best * 1e3, 2)
        out[f"pose_{name}_subset_cpu_time_per_call_ms"] = round(cpu * 1e3, 2)
        jac_t, _, _ = _best_time(lambda f=fp: ef.contact_jacobian(insert, f), args.calls)
        out[f"pose_{name}_jacobian_ms"] = round(jac_t * 1e3, 3)
        load_t, _, _ = _best_time(lambda f=fp: ef.contact_loads(insert, f, masks), args.calls)
        out[f"pose_{name}_loads_ms"] = round(load_t * 1e3, 3)

    # pose D (load-controlled): the femoral component carries a vertical load W through its
    # frame origin; Newton with the analytic Jacobian on (tx, ty, tz, roll about x through that
    # origin) for F = (0, -W, 0) on the insert and no varus-valgus moment about the origin
    for mat_name, mat in materials.items():
        target = insert.with_layer(**mat)
        rot, trans = poses["C"]
        rot, trans = rot.copy(), trans.copy()
        prev = None
        for iteration in range(40):  # noqa: B007 (reported below)
            fp = ef.contact_pressures(target, femur, rot, trans, previous=prev)
            prev = fp
            load = ef.contact_load(target, fp, reference_point_m=trans)
            res = np.array([*(load.force_N - [0.0, -args.load, 0.0]), load.moment_Nm[0]])
            if np.abs(res[:3]).max() < 1e-4 * args.load and abs(res[3]) < 1e-6 * args.load:
                break
            jac = ef.contact_jacobian(target, fp, reference_point_m=trans)[:4, :4]
            dx = np.linalg.lstsq(jac, -res, rcond=None)[0]
            limit = np.array([2e-4, 5e-5, 2e-4, 2e-3])  # m and rad per iteration
            dx *= min(1.0, float(np.min(limit / np.maximum(np.abs(dx), 1e-300))))
            trans = trans + dx[:3]
            rot = _rot_x(dx[3]) @ rot
        key = f"pose_D_{mat_name}"
        out[key + "_iterations"] = iteration
        out[key + "_translation_mm"] = [round(float(v) * 1e3, 4) for v in trans]
        out[key + "_max_depth_mm"] = round(float(fp.depth_m.max()) * 1e3, 4)
        for region, load in ef.contact_loads(target, fp, masks).items():
            out[f"{key}_{region}_force_N"] = [round(float(v), 2) for v in load.force_N]
            out[f"{key}_{region}_cop_mm"] = [
                round(float(v) * 1e3, 2) for v in load.centre_of_pressure_m
            ]
            out[f"{key}_{region}_area_mm2"] = round(load.contact_area_m2 * 1e6, 2)
            out[f"{key}_{region}_peak_pressure_MPa"] = round(load.peak_pressure_Pa / 1e6, 3)

    # brute-force check of pose C on the insert faces near contact (femur cut to reach)
    rot, trans = poses["C"]
    fp = ef.contact_pressures(insert, femur, rot, trans)
    cont = insert.centres_m[fp.in_contact]
    near = (np.linalg.norm(insert.centres_m[:, None, :] - cont[None, ::25, :], axis=2) < 0.004).any(
        1
    )
    sub = rc.ContactMesh.from_arrays(insert.vertices_m, insert.faces[near])
    femur_pos = femur.centres_m @ rot.T + trans
    reach = (np.linalg.norm(femur_pos[:, None, :] - cont[None, ::25, :], axis=2) < 0.008).any(1)
    femur_sub = rc.ContactMesh.from_arrays(femur.vertices_m, femur.faces[reach])
    t0 = time.perf_counter()
    ref = rc.reference_depths_m(sub, femur_sub, rot, trans)
    out["dm_check_all_pairs"] = f"{sub.n_faces} x {femur_sub.n_faces}"
    out["dm_check_all_pairs_s"] = round(time.perf_counter() - t0, 3)
    out["dm_check_max_depth_difference_m"] = float(np.abs(ref - fp.depth_m[near]).max())
    # the all-pairs cost scales with the number of pairs: estimate it for the full DM meshes
    pairs = sub.n_faces * femur_sub.n_faces
    out["dm_all_pairs_estimate_s"] = round(
        out["dm_check_all_pairs_s"] * insert.n_faces * femur.n_faces / pairs, 1
    )

    if args.json:
        harness.print_json(out)
    else:
        harness.print_header()
        for key, value in out.items():
            print(f"{key:58s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
