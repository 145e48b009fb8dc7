"""Cost of the transient mixed-EHL solve per cycle: this tree against a baseline revision.

Times stage 3 (:class:`kneetribo.stages.tribo.TriboContactStage`) on two cycles — the
built-in gait example (``kneetribo.examples.gait_like_cycle()``, 28.3 mm contact) and a real
DM treadmill cycle through the example study's chain (medial compartment, from a stage-1
cycle file; skipped when the file is missing) — for the code of this tree and for the code
of a baseline git revision (``--baseline``, default the commit before the step-cost work;
its ``src`` is exported with ``git archive`` into a temporary directory). Run::

    KNEETRIBO_DATA=/work/shared/data python benchmarks/speed/ehl_step_cost.py [--repeats 3]
        [--baseline REV | --no-baseline] [--cycle-file PATH] [--cavitation {penalty,jfo}]
        [--roughness RMS_M] [--json]

Each timing is one child process per code version and repeat, the two versions alternating
(a loaded, shared machine then slows both alike); the best of ``--repeats`` is reported.
BLAS threads are pinned to one before NumPy loads; a child builds the Greenwood–Tripp
table and runs each cycle once untimed before timing. The children also save the accepted
steps, and the parent reports how far this tree's results are from the baseline's: same
number of accepted steps, bitwise equality of all fields, else max |dp|/p_max and
max |dh|/h over the run.

``--cavitation`` sets the gait example's cavitation model in both versions (the stage's
other settings unchanged; ``penalty``, the option's default, is no longer the settings'
default, which is ``jfo``); ``--cavitation jfo`` times the mass-conserving cavitation;
the agreement then also compares the film content (``max |dtheta|``). The DM cycle's chain
takes its solver settings from the example study, so with ``jfo`` only the gait example is
timed.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

#: The commit before the step-cost work (the "old code path" the ratio is measured against).
DEFAULT_BASELINE = "23cd2ee"
#: Contact length of the gait example [m] (as in benchmarks/speed/ehl.py).
GAIT_CONTACT_LENGTH_M = 0.0283
REPO = harness.REPO
#: DM's treadmill cycle 1 from the example study's stage-1 output, as
#: ``python benchmarks/speed/study.py --part tribo`` leaves it in benchmarks/.cache (skipped when
#: missing; ``--cycle-file`` names another).
DEFAULT_CYCLE_FILE = str(
    harness.CACHE
    / "example-stage1/msk/DM/tmf_slow1/c01"
    / "DM_ngait_tmf_slow1_new_right_cycle1.nc"
)


def _child(
    cycle_file: str | None, out: str, cavitation: str = "penalty", roughness: float | None = None
) -> None:
    """Time each case once (after an untimed run) with the ``kneetribo`` on sys.path."""
    import dataclasses

    import numpy as np

    from kneetribo.examples import gait_like_cycle
    from kneetribo.physics import greenwood_tripp
    from kneetribo.stages.tribo import TriboContactStage

    greenwood_tripp.f52(1.0)  # the table, outside the timings
    cases = {}
    stage, cycle = TriboContactStage(), gait_like_cycle()
    # always explicit: the settings' default cavitation is JFO since af1213c
    solver = dataclasses.replace(stage.solver, cavitation=cavitation)
    stage = dataclasses.replace(stage, solver=solver)
    if roughness is not None:  # e.g. 0: the smooth gait example
        stage = dataclasses.replace(stage, roughness_rms_m=roughness)
    cases["gait"] = lambda: stage.run(cycle, GAIT_CONTACT_LENGTH_M)
    if cycle_file and cavitation == "penalty":
        from kneetribo.io.cycle_files import read_stage1_cycle
        from kneetribo.study.config import example_study_path, load_study

        chain = load_study(example_study_path()).chain()
        inputs = chain.compartment_inputs(read_stage1_cycle(cycle_file))
        cases["dm_medial"] = lambda: chain.run_compartment(inputs, "medial")
    timings, arrays = {}, {}
    for name, run in cases.items():
        run()
        start = time.perf_counter()
        result = run()
        timings[name] = time.perf_counter() - start
        sol = result.solution
        prof = sol.profiles
        arrays[f"{name}_time"] = sol.time_s
        arrays[f"{name}_pressure"] = prof.fluid_pressure_Pa + prof.asperity_pressure_Pa
        arrays[f"{name}_fluid"] = prof.fluid_pressure_Pa
        arrays[f"{name}_film"] = prof.film_thickness_m
        arrays[f"{name}_iterations"] = sol.newton_iterations
        arrays[f"{name}_factorisations"] = sol.factorisations
        arrays[f"{name}_rejected"] = np.array(sol.rejected_steps)
        if getattr(sol, "film_content", None) is not None:
            arrays[f"{name}_content"] = sol.film_content
    np.savez(out, **arrays)
    print(json.dumps(timings))


def _run_child(
    src: Path, cycle_file: str | None, out: Path, cavitation: str, roughness: float | None
) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), MPLBACKEND="Agg")
    cmd = [sys.executable, __file__, "--child", "--out", str(out), "--cavitation", cavitation]
    if roughness is not None:
        cmd += ["--roughness", repr(roughness)]
    if cycle_file:
        cmd += ["--cycle-file", cycle_file]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _agreement(baseline: Path, current: Path, name: str) -> dict:
    import numpy as np

    a, b = np.load(baseline), np.load(current)
    keys = [k for k in a.files if k.startswith(name + "_")]
    report = {
        "steps": [int(a[f"{name}_time"].size), int(b[f"{name}_time"].size)],
        "rejected": [int(a[f"{name}_rejected"]), int(b[f"{name}_rejected"])],
    }
    for key in ("iterations", "factorisations"):
        report[key] = [int(np.sum(a[f"{name}_{key}"])), int(np.sum(b[f"{name}_{key}"]))]
    if report["steps"][0] != report["steps"][1]:
        return report
    report["bitwise"] = all(np.array_equal(a[k], b[k]) for k in keys)
    p, q = a[f"{name}_pressure"], b[f"{name}_pressure"]
    h, g = a[f"{name}_film"], b[f"{name}_film"]
    report["max_dp_over_pmax"] = float(np.max(np.abs(p - q)) / np.max(np.abs(p)))
    report["max_dh_over_h"] = float(np.max(np.abs(h - g) / h))
    report["max_dt_s"] = float(np.max(np.abs(a[f"{name}_time"] - b[f"{name}_time"])))
    if f"{name}_content" in a.files and f"{name}_content" in b.files:
        theta = np.abs(a[f"{name}_content"] - b[f"{name}_content"])
        report["max_dtheta"] = float(np.max(theta))
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (best of)")
    parser.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision to compare")
    parser.add_argument("--no-baseline", action="store_true", help="time this tree only")
    parser.add_argument("--cycle-file", default=DEFAULT_CYCLE_FILE, help="stage-1 cycle .nc")
    parser.add_argument(
        "--cavitation",
        choices=("penalty", "jfo"),
        default="penalty",
        help="cavitation model of both versions (jfo: the gait example only)",
    )
    parser.add_argument(
        "--roughness",
        type=float,
        default=None,
        help="the gait example's roughness RMS [m] (0: smooth; default the stage's)",
    )
    harness.add_json_flag(parser)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    cycle_file = args.cycle_file if args.cycle_file and Path(args.cycle_file).exists() else None
    if args.child:
        _child(cycle_file, args.out, args.cavitation, args.roughness)
        return 0
    if args.cavitation != "penalty" or args.roughness is not None:
        cycle_file = None  # the study chain's settings are the study's
    elif cycle_file is None:
        print(f"note: {args.cycle_file} not found: gait example only", file=sys.stderr)

    with tempfile.TemporaryDirectory(prefix="ehl_step_cost_") as tmp:
        tmp = Path(tmp)
        versions = {"current": REPO / "src"}
        if not args.no_baseline:
            archive = subprocess.run(
                ["git", "-C", str(REPO), "archive", args.baseline, "src"],
                capture_output=True,
                check=True,
            ).stdout
            subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
            versions = {"baseline": tmp / "src", **versions}
        best: dict[str, dict[str, float]] = {v: {} for v in versions}
        for _ in range(args.repeats):
            for version, src in versions.items():
                timings = _run_child(
                    src, cycle_file, tmp / f"{version}.npz", args.cavitation, args.roughness
                )
                for name, seconds in timings.items():
                    best[version][name] = min(best[version].get(name, float("inf")), seconds)
        out = {"repeats": args.repeats, "cavitation": args.cavitation, "best_s": best}
        if "baseline" in versions:
            out["baseline"] = args.baseline
            out["speedup"] = {
                name: best["baseline"][name] / best["current"][name] for name in best["current"]
            }
            out["agreement"] = {
                name: _agreement(tmp / "baseline.npz", tmp / "current.npz", name)
                for name in best["current"]
            }
    if args.json:
        harness.print_json(out)
        return 0
    harness.print_header()
    for name in best["current"]:
        line = f"{name:10s} current {best['current'][name]:.3f} s"
        if "speedup" in out:
            agree = out["agreement"][name]
            line += (
                f"  baseline ({args.baseline}) {best['baseline'][name]:.3f} s"
                f"  speed-up {out['speedup'][name]:.2f}x"
                f"  steps {agree['steps'][0]}/{agree['steps'][1]}"
                f"  rejected {agree['rejected'][0]}/{agree['rejected'][1]}"
            )
            if "bitwise" in agree:
                line += "  bitwise" if agree["bitwise"] else (
                    f"  max|dp|/pmax {agree['max_dp_over_pmax']:.2e}"
                    f"  max|dh|/h {agree['max_dh_over_h']:.2e}"
                )
                if "max_dtheta" in agree and not agree["bitwise"]:
                    line += f"  max|dtheta| {agree['max_dtheta']:.2e}"
            if "iterations" in agree:
                line += (
                    f"  iterations {agree['iterations'][0]}/{agree['iterations'][1]}"
                    f"  factorisations {agree['factorisations'][0]}/"
                    f"{agree['factorisations'][1]}"
                )
        print(line)
    print(
        f"(cavitation {args.cavitation}; best of {args.repeats}, one child process per "
        "version and repeat, alternating)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
