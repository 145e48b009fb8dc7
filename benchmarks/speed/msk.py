"""Benchmark: stage 1 on one DM og1 gait cycle, free-body knee vs force-dependent knee, or
(``--model``) the whole of stage 1 on DM.osim itself.

Run with ``KNEETRIBO_DATA`` set: ``python benchmarks/speed/msk.py [--model] [--json]``.

``--model``: ``run_subject_model_msk`` on og1 from a fresh cache, twice in the same process:
the first run pays the one-off ``dmmodel`` step (model copies and the passive sweep of the IK
couplers, the same for every trial of the machine), the second reuses it (the cost of a
further trial), so the per-cycle cost is measured beside the one-off one. Per step seconds;
for the knee-and-muscle solve its linearisations, OpenSim poses, the seconds in the OpenSim
poses, in the contact evaluations and in the rest (recruitment, bookkeeping); target
≤ 90 s for one cycle from IK to the knee solve.

Default: one fresh cache: the
free-body run (IK + ID + SO + JR; target ≤ 60 s on 2 cores) comes first, then the
force-dependent knee on the *same* cache, so the second run adds only the step ``contact``
(muscles and DM's implant knee per frame; target ≤ 3 min per cycle on one core). Prints a JSON
with the seconds of each step and the ratio of the two totals.

Either way the output is one JSON object (indented), with the machine header under
``"machine"``; ``--json`` is accepted for uniformity with the other benchmarks.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads (see README)

from kneetribo.data import example_file  # noqa: E402
from kneetribo.msk.pipeline import MeasuredGrf, MskSettings, TrialInputs, run_msk  # noqa: E402


def _run(knee_model: str, folder: Path, cache: Path) -> dict:
    trc = example_file("grand-challenge-dm/motion/DM_ngait_og1_new.trc")
    xml = example_file("grand-challenge-dm/motion/DM_ngait_og1_external_loads.xml")
    start = time.perf_counter()
    result = run_msk(
        TrialInputs(trc, 70.0),
        MeasuredGrf(xml),
        out_dir=folder / knee_model,
        cache_dir=cache,
        settings=MskSettings(side="right", max_cycles=1, knee_model=knee_model),
        progress=lambda _: None,
    )
    total = time.perf_counter() - start
    out = {"total_wall_s": total, "steps_s": result.step_seconds,
           "cache_hits": result.cache_hits, "peak_force_bw": result.peak_force_bw}
    if knee_model == "force-dependent":
        cycles = result.contact_split["cycles"]
        out["contact_s_per_cycle"] = [c["seconds"] for c in cycles.values()]
        out["frames_not_converged"] = [len(c["failed"]) for c in cycles.values()]
    return out


def _run_own_model(folder: Path, models_cache: Path) -> dict:
    from kneetribo.msk.subject_pipeline import run_subject_model_msk

    trc = example_file("grand-challenge-dm/motion/DM_ngait_og1_new.trc")
    xml = example_file("grand-challenge-dm/motion/DM_ngait_og1_external_loads.xml")
    grf = example_file("grand-challenge-dm/motion/DM_ngait_og1_grf.sto")
    model = example_file("grand-challenge-dm/model/DM.osim")
    start = time.perf_counter()
    result = run_subject_model_msk(
        TrialInputs(trc, 69.98), MeasuredGrf(xml, grf), model=model, out_dir=folder,
        models_cache_dir=models_cache, settings=MskSettings(side="right"),
        progress=lambda _: None)
    total = time.perf_counter() - start
    steps = result.step_seconds
    per_cycle = total - steps.get("dmmodel", 0.0)
    frames = result.frames[0]
    work = frames["work"]
    solve = steps["kneemuscle_cycle1"]
    return {"total_wall_s": total, "steps_s": steps, "per_cycle_s": per_cycle,
            "frames_converged": frames["converged"], "frames": frames["frames"],
            "iterations": frames["iterations"], "work": work,
            "solve_other_s": solve - work["opensim_s"] - work["contact_s"],
            "ms_per_linearization": 1e3 * (work["opensim_s"] + work["contact_s"])
            / max(work["linearizations"], 1),
            "peaks": result.peaks[0]}


def main_own_model() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        first = _run_own_model(folder / "first", folder / "models")
        second = _run_own_model(folder / "second", folder / "models")
    harness.print_json({"first_run": first, "second_run": second,
                        "target_s_per_cycle": 90.0,
                        "ratio_second_to_first": second["total_wall_s"] / first["total_wall_s"]},
                       indent=1, default=str)


def main(argv: list[str] | None = None) -> None:
    """Both knees on one fresh cache (or ``--model``); per-step seconds and the ratio as JSON."""
    parser = argparse.ArgumentParser(
        description="Benchmark of stage 1 on one DM og1 gait cycle: free-body vs force-dependent"
        " knee, or (--model) the whole of stage 1 on DM.osim."
    )
    parser.add_argument(
        "--model",
        action="store_true",
        help="the whole of stage 1 on DM.osim (run_subject_model_msk), twice from a fresh cache",
    )
    harness.add_json_flag(parser, help="the same JSON object as the default output")
    args = parser.parse_args(argv)
    if args.model:
        main_own_model()
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        free = _run("free-body", folder, folder / "cache")
        fdk = _run("force-dependent", folder, folder / "cache")
    core = sum(free["steps_s"][k] for k in ("ik", "id", "so", "jr"))
    harness.print_json({
        "free_body": free,
        "force_dependent": fdk,
        "free_body_ik_id_so_jr_s": core,
        "free_body_target_s": 60.0,
        "force_dependent_contact_target_s_per_cycle": 180.0,
        "ratio_force_dependent_step_to_free_body_stage": (
            fdk["contact_s_per_cycle"][0] / free["total_wall_s"]),
    }, indent=1)


if __name__ == "__main__":
    main()
