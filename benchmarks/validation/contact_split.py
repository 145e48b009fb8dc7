"""Contact-based medial/lateral split of a stage-1 cycle on DM's implant knee (benchmark).

Solves every frame of a stage-1 per-cycle file on DM's knee (ligaments + elastic-foundation
contact; :mod:`kneetribo.msk.knee.contact_split`), saves the per-frame result, and compares it
with the free-body split of the same cycle, with DM's fluoroscopy and (``--tribo``) in
stage 3. Run (2 shared cores: ~2-4 min for 101 frames, stage 3 ~10 s)::

    PYTHONPATH=src KNEETRIBO_DATA=/work/shared/data OPENBLAS_NUM_THREADS=1 \\
        python benchmarks/validation/contact_split.py CYCLE.nc --model SCALED.osim --out OUT \\
        [--tribo]

``--model``: the stage-1 scaled model (``cache/scale-*/subject.osim``) for the reaction's
reference point; without it the knee centres are identified. Prints the per-frame progress
and the summary (``OUT/contact_split_summary.json``, with the machine header under
``"machine"``); ``--json``: the progress on stderr, only the summary (one JSON object, with the
header) on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402


def _peaks(total, percent):
    first = np.flatnonzero(percent <= 35)
    second = np.flatnonzero((percent > 35) & (percent <= 65))
    i1 = first[np.argmax(total[first])]
    i2 = second[np.argmax(total[second])]
    # mid-stance: the valley between the peaks
    between = np.arange(i1, i2 + 1)
    mid = between[np.argmin(total[between])]
    return {"peak1": int(i1), "mid_stance": int(mid), "peak2": int(i2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("cycle")
    ap.add_argument("--model", default=None)
    ap.add_argument("--out", default="kneetribo-results/contact_split")
    ap.add_argument("--frames", default=None, help="e.g. 0:101:5")
    ap.add_argument("--tribo", action="store_true")
    ap.add_argument("--chain-from", default=None,
                    help="a study's tribo task file (.nc) whose chain (implant, tribo) to use")
    ap.add_argument("--key-frames", default=None,
                    help="frames to tabulate, name=index,... (default: peaks and valley)")
    harness.add_json_flag(ap, help="progress on stderr; the summary (one JSON object) on stdout")
    args = ap.parse_args()
    log = sys.stderr if args.json else sys.stdout
    if not args.json:
        harness.print_header()
    data = Path(os.environ.get("KNEETRIBO_DATA", "/work/shared/data"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from kneetribo.io.cycle_files import read_stage1_cycle
    from kneetribo.msk.knee.contact_paths import reaction_with_contact
    from kneetribo.msk.knee.contact_split import (
        ReactionFrameMap,
        fluoroscopy_comparison,
        solve_contact_cycle,
    )
    from kneetribo.msk.knee.equilibrium import KneeEquilibrium

    reaction = read_stage1_cycle(args.cycle)
    fmap = (ReactionFrameMap.from_scaled_model(args.model, side=reaction.side)
            if args.model else ReactionFrameMap(side=reaction.side))
    frames = None
    if args.frames:
        a, b, c = (int(x) for x in args.frames.split(":"))
        frames = list(range(a, b, c))
    t0 = time.perf_counter()
    knee = KneeEquilibrium.from_dm(data, out / "model")
    t_load = time.perf_counter() - t0

    def progress(j, n, res):
        print(f"{j + 1}/{n} {res.report.summary()} med {res.contact_force_N['medial']:.0f} "
              f"lat {res.contact_force_N['lateral']:.0f}", file=log, flush=True)

    t0 = time.perf_counter()
    result = solve_contact_cycle(knee, reaction, frames=frames, frame_map=fmap,
                                 progress=progress)
    t_cycle = time.perf_counter() - t0
    result.save_npz(out / "contact_split.npz")
    with open(out / "contact_split_frames.json", "w") as fh:
        json.dump(result.table(), fh, indent=1)

    percent = 100.0 * (result.time_s - reaction.time_s[0]) / (
        reaction.time_s[-1] - reaction.time_s[0])
    total_c = result.force_magnitude_N("medial") + result.force_magnitude_N("lateral")
    summary = {
        "source": reaction.source, "frame_point_m": list(fmap.point_m),
        "model_load_s": t_load, "cycle_s": t_cycle, "n_frames": len(result.time_s),
        "time_per_frame_s": {"mean": float(result.time_per_frame_s.mean()),
                             "median": float(np.median(result.time_per_frame_s)),
                             "max": float(result.time_per_frame_s.max())},
        "iterations": {"mean": float(result.iterations.mean()),
                       "max": int(result.iterations.max())},
        "failed_frames": result.failed_frames(),
        "force_residual_N_max": float(result.force_residual_N.max()),
        "moment_residual_Nm_max": float(result.moment_residual_Nm.max()),
    }
    # free-body split of the same frames
    from kneetribo.physics.load_split import split_medial_lateral
    from kneetribo.stages.implant import ImplantGeometry

    implant = ImplantGeometry.from_stl(
        data / "grand-challenge-dm" / "implant" / "femoral_component_contact.stl",
        data / "grand-challenge-dm" / "implant" / "tibial_insert_contact.stl", side="right") \
        if hasattr(ImplantGeometry, "from_stl") else None
    d = implant.condyle_spacing_m
    fb = split_medial_lateral(result.reaction_force_N[:, 1], result.reaction_moment_Nm[:, 0],
                              d, reaction.side)
    fb_share = fb.medial_N / (fb.medial_N + fb.lateral_N)
    jr = np.linalg.norm(result.reaction_force_N, axis=1)
    if args.key_frames:
        idx = {k: int(v) for k, v in (x.split("=") for x in args.key_frames.split(","))}
    elif frames is None:
        idx = _peaks(jr, percent)
    else:
        idx = {}
    rows = {}
    for name, i in idx.items():
        rows[name] = {
            "percent": float(percent[i]), "flexion_deg": float(np.degrees(result.flexion_rad[i])),
            "jr_N": float(jr[i]), "jr_Mx_Nm": float(result.reaction_moment_Nm[i, 0]),
            "contact_medial_N": float(result.force_magnitude_N("medial")[i]),
            "contact_lateral_N": float(result.force_magnitude_N("lateral")[i]),
            "contact_total_N": float(total_c[i]),
            "contact_medial_share": float(result.medial_share[i]),
            "freebody_medial_N": float(fb.medial_N[i]),
            "freebody_lateral_N": float(fb.lateral_N[i]),
            "freebody_medial_share": float(fb_share[i]),
            "ligament_total_N": float(result.ligament_force_total_N[i]),
            "cop_ap_medial_mm": 1e3 * float(result.cop_ap_m["medial"][i]),
            "cop_ap_lateral_mm": 1e3 * float(result.cop_ap_m["lateral"][i]),
            "peak_medial_MPa": 1e-6 * float(result.peak_pressure_Pa["medial"][i]),
            "peak_lateral_MPa": 1e-6 * float(result.peak_pressure_Pa["lateral"][i]),
            "area_medial_mm2": 1e6 * float(result.contact_area_m2["medial"][i]),
            "area_lateral_mm2": 1e6 * float(result.contact_area_m2["lateral"][i]),
            "force_residual_N": float(result.force_residual_N[i]),
            "moment_residual_Nm": float(result.moment_residual_Nm[i]),
        }
    summary["key_frames"] = rows
    summary["condyle_spacing_m"] = d
    summary["contact_over_jr"] = {"mean": float(np.mean(total_c / jr)),
                                  "min": float(np.min(total_c / jr)),
                                  "max": float(np.max(total_c / jr))}
    for c in ("medial", "lateral"):
        summary[f"cop_ap_{c}_mm"] = {"min": 1e3 * float(np.nanmin(result.cop_ap_m[c])),
                                     "max": 1e3 * float(np.nanmax(result.cop_ap_m[c]))}
    fl = data / "grand-challenge-dm" / "fluoroscopy" / "fluoroscopic_gait_data.sto"
    if frames is None and fl.is_file():
        cmp_ = fluoroscopy_comparison(result, fl, percent=percent)
        summary["fluoroscopy"] = {k: v for k, v in cmp_.items() if k.startswith(("rms", "mean"))}
    if args.tribo and frames is None:
        import xarray as xr

        from kneetribo.stages.tribo import TriboContactStage

        chain_json = None
        tasks = Path(args.cycle).parents[3] / "tasks"
        found = ([Path(args.chain_from)] if args.chain_from else
                 sorted(tasks.glob("tribo--DM--c01--*.nc")) if tasks.is_dir() else [])
        for p in found[:1]:
            with xr.open_dataset(p) as ds:
                chain_json = json.loads(ds.attrs["chain"])
        from kneetribo.chain import KneeTriboChain

        tribo, floor, cutoff = TriboContactStage(), 20.0, 6.0
        if chain_json is not None:  # the study's own chain of this cycle's tribo tasks
            from kneetribo.physics.greenwood_tripp import AsperityParameters
            from kneetribo.solvers.ehl.contact import SolverSettings, TimeSettings

            implant = ImplantGeometry.from_dict(chain_json["implant"])
            tj = dict(chain_json["tribo"])
            tj["solver"] = SolverSettings(**tj["solver"])
            tj["time"] = TimeSettings(**tj["time"])
            if tj.get("asperity_parameters"):
                tj["asperity_parameters"] = AsperityParameters(**tj["asperity_parameters"])
            tribo = TriboContactStage(**tj)
            floor = chain_json["minimum_load_N"]
            cutoff = chain_json["kinematics_cutoff_hz"]
        chain = KneeTriboChain(implant, tribo=tribo, minimum_load_N=floor,
                               kinematics_cutoff_hz=cutoff)
        runs = {}
        t0 = time.perf_counter()
        runs["free_body"] = chain.run_cycle(reaction)
        runs["contact_kinematic_u"] = chain.run_cycle(
            reaction_with_contact(reaction, result, velocities=False))
        runs["contact_contact_u"] = chain.run_cycle(reaction_with_contact(
            reaction, result, cutoff_hz=chain.kinematics_cutoff_hz))
        tribo_out = {"time_s": time.perf_counter() - t0}
        for name, run in runs.items():
            r = {}
            for c in ("medial", "lateral"):
                tr = run.tribo[c]
                s = tr.solution.summary
                r[c] = {"max_pressure_MPa": 1e-6 * float(np.nanmax(s.max_total_pressure_Pa)),
                        "solid_friction_impulse_N_s": float(tr.solid_friction_impulse_N_s),
                        "completed": bool(tr.solution.completed),
                        "mean_load_N": float(np.mean(run.inputs.compartment(c).load_N))}
            r["lateral_over_medial_max_pressure"] = (r["lateral"]["max_pressure_MPa"]
                                                     / r["medial"]["max_pressure_MPa"])
            r["lateral_over_medial_friction_impulse"] = (
                r["lateral"]["solid_friction_impulse_N_s"]
                / r["medial"]["solid_friction_impulse_N_s"])
            tribo_out[name] = r
        summary["tribo"] = tribo_out
    with open(out / "contact_split_summary.json", "w") as fh:
        json.dump(harness.with_header(summary), fh, indent=1, default=float)
    if args.json:
        harness.print_json(summary, indent=1, default=float)
    else:
        print(json.dumps(summary, indent=1, default=float))


if __name__ == "__main__":
    main()
