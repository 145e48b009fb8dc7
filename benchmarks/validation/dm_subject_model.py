"""Stage 1 on DM.osim itself, validated against DM's instrumented knee and fluoroscopy.

For each DM trial (overground og1, og3–og7, og9 — og2 and og8 are not in the data — and, with
``--treadmill``, the treadmill trial's first ``--treadmill-cycles`` cycles) and each
recruitment preset (``volume-weighted-2``, ``paper``) this runs, as users do (the CLI in a
subprocess)::

    kneetribo msk TRIAL.trc --grf … --external-loads … --mass 69.98 --side right \\
        --model grand-challenge-dm/model/DM.osim --recruitment PRESET --out OUT/PRESET/TRIAL

and tabulates per cycle, on the 101 points of the cycle file:

- tibiofemoral contact force ``|F_med| + |F_lat|``: first peak (0–35 %), mid-stance trough,
  second peak (35–65 %) [BW] by :func:`kneetribo.msk.gait_cycles.stance_peaks`, the medial
  share at each peak; the issue's checks: first peak in 2.3–3.3 BW, trough below 0.85 × the
  smaller peak, medial share at the first peak 0.55–0.75;
- the patellofemoral contact force at the first peak [BW];
- frames converged; largest residual in stance;
- pelvis residuals: the inverse-dynamics generalized forces of the pelvis (no residual
  actuators in the solve: what the model cannot explain), max |F| and |M| over the right
  stance (heel strike to toe-off of the right plate);
- DM's fluoroscopy (:func:`kneetribo.msk.knee.contact_split.fluoroscopy_comparison` on the solved
  implant pose): RMS of AP, IE, VV (and flexion), with and without the mean offset, at the same
  % of the cycle. The fluoroscopy is one cycle of another gait session.

Writes ``OUT/dm_subject_model.json`` (with the machine header under ``"machine"``) and
``OUT/dm_subject_model.md`` and prints the tables; ``--json``: the progress on stderr and
``dm_subject_model.json``'s object on stdout. The instrumented
knee's first peaks (about 2.5–3.1 BW over og1–og9, og1 ≈ 2.8 BW) are from
``../shared/notes/knee-force.md``: the eTibia channels are not in the data. Run from the
repository root::

    KNEETRIBO_DATA=../shared/data python benchmarks/validation/dm_subject_model.py --out OUT \\
        [--trials og1 og3] [--presets volume-weighted-2] [--no-run] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

TRIALS = ("og1", "og3", "og4", "og5", "og6", "og7", "og9")
PRESETS = ("volume-weighted-2", "paper")
MASS_KG = 69.98
CLI = [sys.executable, "-c", "from kneetribo.cli.main import cli; cli()", "msk"]
#: The issue's acceptance bands.
FIRST_PEAK_BW = (2.3, 3.3)
TROUGH_RATIO = 0.85
MEDIAL_SHARE = (0.55, 0.75)


def data_root() -> Path:
    return Path(os.environ.get("KNEETRIBO_DATA", "../shared/data")).resolve()


def run_trial(trial: str, preset: str, out: Path, extra: list[str]) -> dict:
    m = data_root() / "grand-challenge-dm" / "motion"
    grf = m / (f"DM_ngait_{trial}_grf_filt.sto" if trial.startswith("tmf")
               else f"DM_ngait_{trial}_grf.sto")
    cmd = [*CLI, str(m / f"DM_ngait_{trial}_new.trc"), "--grf", str(grf),
           "--external-loads", str(m / f"DM_ngait_{trial}_external_loads.xml"),
           "--mass", f"{MASS_KG:g}", "--side", "right",
           "--model", str(data_root() / "grand-challenge-dm" / "model" / "DM.osim"),
           "--recruitment", preset, *extra, "--out", str(out)]
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(out / "msk.log", "w") as log:
        rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode
    return {"command": " ".join(shlex.quote(c) for c in cmd), "returncode": rc,
            "wall_s": time.perf_counter() - t0}


def right_stance(trial: str, cycle) -> dict:
    """Toe-off of the right plate contact that starts the cycle (dm_overground's reading)."""
    from dm_overground import right_stance as plate_stance  # the sibling benchmark script

    m = data_root() / "grand-challenge-dm" / "motion"
    stance = plate_stance(m / f"DM_ngait_{trial}_external_loads.xml",
                          m / (f"DM_ngait_{trial}_grf_filt.sto" if trial.startswith("tmf")
                               else f"DM_ngait_{trial}_grf.sto"), cycle)
    if stance["toe_off_percent"] is None:
        return {"toe_off_percent": 62.0}  # no plate contact found: a typical toe-off
    return stance


def analyse_cycle(nc: Path, out: Path, trial: str) -> dict:
    import xarray as xr

    from kneetribo.msk.gait_cycles import body_weight_n, stance_peaks
    from kneetribo.msk.knee.contact_split import fluoroscopy_comparison
    from kneetribo.msk.knee.contact_step import load_contact_cycle

    with xr.open_dataset(nc) as ds:
        ds = ds.load()
    bw = body_weight_n(float(ds.attrs["mass_kg"]))
    pct = ds["percent"].values
    med = np.linalg.norm([ds[f"contact_force_medial_{a}_N"].values for a in "xyz"], axis=0)
    lat = np.linalg.norm([ds[f"contact_force_lateral_{a}_N"].values for a in "xyz"], axis=0)
    total = (med + lat) / bw
    share = med / np.maximum(med + lat, 1e-9)
    peaks = stance_peaks(pct, total)

    def at(i, clear=True):
        if i is None:
            return None
        return {"percent": float(pct[i]), "bw": float(total[i]), "medial_share": float(share[i]),
                "clear": bool(clear)}

    first = at(peaks.peak1_index, peaks.peak1_clear)
    second = at(peaks.peak2_index, peaks.peak2_clear)
    trough = at(peaks.trough_index)
    time_s = ds["time_s"].values
    cycle = (float(time_s[0]), float(time_s[-1]))
    stance = right_stance(trial, cycle)
    in_stance = pct <= stance["toe_off_percent"]
    checks = {
        "first_peak_in_band": first is not None and first["clear"]
        and FIRST_PEAK_BW[0] <= first["bw"] <= FIRST_PEAK_BW[1],
        "trough_below": trough is not None and second is not None
        and trough["bw"] < TROUGH_RATIO * min(first["bw"], second["bw"]),
        "medial_share_first": first is not None
        and MEDIAL_SHARE[0] <= first["medial_share"] <= MEDIAL_SHARE[1],
    }
    ident = _pelvis_from_id(out, time_s, stance, bw)
    split = None
    for p in sorted((out / "cache").glob("kneemuscle-*/contact.npz")):
        s = load_contact_cycle(p)
        if len(s.time_s) == len(time_s) and np.allclose(s.time_s, time_s, atol=1e-9):
            split = s
    fluoro = {}
    if split is not None:
        cmp_ = fluoroscopy_comparison(split, data_root() / "grand-challenge-dm" / "fluoroscopy"
                                      / "fluoroscopic_gait_data.sto")
        fluoro = {k: v for k, v in cmp_.items() if k.startswith(("rms_", "mean_diff_"))}
    conv = ds["contact_converged"].values > 0.5
    return {
        "file": str(nc), "cycle_s": cycle, "first": first, "trough": trough, "second": second,
        "checks": checks,
        "pf_at_first_bw": None if first is None else float(
            ds["pf_contact_force_N"].values[peaks.peak1_index] / bw),
        "frames": int(len(conv)), "converged": int(conv.sum()),
        "converged_in_stance": f"{int(conv[in_stance].sum())}/{int(in_stance.sum())}",
        "toe_off_percent": stance["toe_off_percent"],
        "pelvis": ident, "fluoroscopy": fluoro,
        "reserve_max_Nm": float(max(np.abs(ds[v].values).max() for v in ds.data_vars
                                    if v.startswith("reserve_"))),
    }


def tribo_ratios(nc: Path) -> dict:
    """Stages 2 and 3 on the cycle file with the example study's chain (the paper's
    materials, lubricant, roughness; DM's implant from its STLs): per compartment the
    largest total pressure and the solid-friction impulse, and the lateral/medial ratios the
    paper's conclusions rest on (pressure, friction: 0.70-0.75 in the paper)."""
    from kneetribo.chain import KneeTriboChain
    from kneetribo.io.cycle_files import read_stage1_cycle
    from kneetribo.stages.implant import ImplantGeometry

    implant = data_root() / "grand-challenge-dm" / "implant"
    chain = KneeTriboChain(ImplantGeometry.from_stl(implant / "femoral_component_contact.stl",
                                                   implant / "tibial_insert_contact.stl"))
    result = chain.run_cycle(read_stage1_cycle(nc))
    out = {}
    for c, r in result.tribo.items():
        s = r.solution.summary
        out[c] = {"max_pressure_MPa": float(np.max(s.max_total_pressure_Pa)) / 1e6,
                  "min_lambda": float(np.nanmin(s.min_film_thickness_m)) / 1.95e-6,
                  "friction_impulse_N_s": float(r.solid_friction_impulse_N_s),
                  "completed": bool(r.solution.completed)}
    out["lateral_to_medial_pressure"] = (out["lateral"]["max_pressure_MPa"]
                                         / out["medial"]["max_pressure_MPa"])
    out["lateral_to_medial_friction"] = (out["lateral"]["friction_impulse_N_s"]
                                         / out["medial"]["friction_impulse_N_s"])
    return out


def _pelvis_from_id(out: Path, time_s, stance, bw) -> dict:
    from kneetribo.io.sto import read_sto

    files = sorted((out / "cache").glob("id-*/id.sto"))
    if not files:
        return {}
    t = read_sto(files[-1])
    a, b = time_s[0], time_s[-1]
    toe = a + stance["toe_off_percent"] / 100.0 * (b - a)
    sel = (t.time_s >= a) & (t.time_s <= toe)
    f = np.linalg.norm([t.column(f"pelvis_t{x}_force") for x in "xyz"], axis=0)[sel]
    m = np.linalg.norm([t.column(f"pelvis_{x}_moment") for x in ("tilt", "list", "rot")],
                       axis=0)[sel]
    return {"max_F_N": float(f.max()), "max_F_pct_bw": float(100 * f.max() / bw),
            "max_M_Nm": float(m.max())}


def _cell(p):
    if p is None:
        return "—"
    mark = "" if p.get("clear", True) else " (no clear peak)"
    return f"{p['bw']:.2f} @ {p['percent']:.0f} % ({p['medial_share']:.2f}){mark}"


def markdown(result: dict) -> str:
    lines = ["| preset | trial | 1st peak [BW] (medial share) | trough [BW] | 2nd peak [BW] "
             "(medial share) | checks 1st / trough / share | PF at 1st [BW] | converged "
             "(stance) | pelvis max F [N] (% BW) / M [N m] | fluoroscopy RMS AP [mm] / IE [°] "
             "/ VV [°] (offset removed) | wall [s] |", "|" + " --- |" * 11]
    for preset, trials in result["runs"].items():
        for trial, run in trials.items():
            for c in run.get("cycles", []):
                ch = c["checks"]
                fl = c["fluoroscopy"]
                fl_cell = "—" if not fl else (
                    f"{1e3 * fl['rms_ap_m']:.1f} ({1e3 * fl['rms_ap_m_offset_removed']:.1f}) / "
                    f"{np.degrees(fl['rms_ie_rad']):.1f} "
                    f"({np.degrees(fl['rms_ie_rad_offset_removed']):.1f}) / "
                    f"{np.degrees(fl['rms_vv_rad']):.1f} "
                    f"({np.degrees(fl['rms_vv_rad_offset_removed']):.1f})")
                pel = c["pelvis"]
                lines.append(
                    f"| {preset} | {trial} | {_cell(c['first'])} | {_cell(c['trough'])} | "
                    f"{_cell(c['second'])} | "
                    + " / ".join("yes" if ch[k] else "**no**" for k in
                                 ("first_peak_in_band", "trough_below", "medial_share_first"))
                    + f" | {c['pf_at_first_bw']:.2f} | {c['converged']}/{c['frames']} "
                    f"({c['converged_in_stance']}) | {pel.get('max_F_N', float('nan')):.0f} "
                    f"({pel.get('max_F_pct_bw', float('nan')):.1f} %) / "
                    f"{pel.get('max_M_Nm', float('nan')):.0f} | {fl_cell} | "
                    f"{run.get('wall_s', float('nan')):.0f} |")
            if run.get("returncode"):
                lines.append(f"| {preset} | {trial} | failed (exit {run['returncode']}, see "
                             f"its msk.log) |" + " |" * 9)
    tribo = [(p, t, c) for p, trials in result["runs"].items() for t, run in trials.items()
             for c in run.get("cycles", []) if c.get("tribo")]
    if tribo:
        lines += ["", "| preset | trial | max pressure med / lat [MPa] | lat/med pressure | "
                  "friction impulse med / lat [N s] | lat/med friction | min λ med / lat |",
                  "|" + " --- |" * 7]
        for p, t, c in tribo:
            tr = c["tribo"]
            m, lat = tr["medial"], tr["lateral"]
            lines.append(
                f"| {p} | {t} | {m['max_pressure_MPa']:.2f} / {lat['max_pressure_MPa']:.2f} | "
                f"{tr['lateral_to_medial_pressure']:.2f} | {m['friction_impulse_N_s']:.1f} / "
                f"{lat['friction_impulse_N_s']:.1f} | {tr['lateral_to_medial_friction']:.2f} | "
                f"{m['min_lambda']:.2f} / {lat['min_lambda']:.2f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--trials", nargs="+", default=list(TRIALS))
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=PRESETS)
    ap.add_argument("--treadmill", action="store_true",
                    help="also the treadmill trial (tmf_slow1)")
    ap.add_argument("--treadmill-cycles", type=int, default=2)
    ap.add_argument("--no-run", action="store_true", help="tabulate existing outputs")
    ap.add_argument("--tribo", action="store_true",
                    help="also stages 2-3 on every cycle (lateral/medial ratios)")
    harness.add_json_flag(ap, help="progress on stderr; the result (one JSON object) on stdout")
    args = ap.parse_args()
    log = sys.stderr if args.json else sys.stdout
    if not args.json:
        harness.print_header()
    trials = list(args.trials) + (["tmf_slow1"] if args.treadmill else [])
    result = {"mass_kg": MASS_KG, "bands": {"first_peak_bw": FIRST_PEAK_BW,
                                            "trough_ratio": TROUGH_RATIO,
                                            "medial_share": MEDIAL_SHARE}, "runs": {}}
    for preset in args.presets:
        result["runs"][preset] = {}
        for trial in trials:
            out = args.out / preset / trial
            extra = (["--max-cycles", str(args.treadmill_cycles)]
                     if trial.startswith("tmf") else [])
            run = ({"returncode": 0} if args.no_run
                   else run_trial(trial, preset, out, extra))
            print(f"{preset} {trial}: exit {run['returncode']}"
                  + (f", {run['wall_s']:.0f} s" if "wall_s" in run else ""), file=log,
                  flush=True)
            run["cycles"] = [analyse_cycle(nc, out, trial)
                             for nc in sorted(out.glob("*_cycle*.nc"))]
            if args.tribo:
                for c in run["cycles"]:
                    c["tribo"] = tribo_ratios(Path(c["file"]))
            result["runs"][preset][trial] = run
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "dm_subject_model.json").write_text(
        json.dumps(harness.with_header(result), indent=1, default=str))
    (args.out / "dm_subject_model.md").write_text(markdown(result))
    if args.json:
        harness.print_json(result, indent=1, default=str)
    else:
        print(markdown(result))


if __name__ == "__main__":
    main()
