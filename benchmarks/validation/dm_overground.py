"""DM's overground trials through stage 1 with the force-dependent (contact) knee: one table.

For each DM overground trial (og1, og3–og7, og9; og2 and og8 are not in the data) this runs
``kneetribo msk`` as users do (the CLI, a subprocess; ``--mass 70 --side right`` and the
trial's plates, as in docs/msk.md) with the knee option passed through verbatim, then
tabulates per trial and cycle, for the contact knee and the free-body split of the same
reaction side by side:

- total knee force: first peak, mid-stance trough, second peak [BW]
  (:func:`kneetribo.msk.gait_cycles.stance_peaks` on the 101 points of the cycle file: first
  peak in 0–35 %, second in 35–65 % of the cycle, each the highest local maximum of its
  window that rises ≥ 3 % of the larger peak above the trough; the trough is the minimum
  between the two peaks. A cycle with one clear peak gets no second peak and no trough);
  contact knee: ``|F_med| + |F_lat|`` of the contact forces on the insert; free body:
  ``split_medial_lateral`` of ``F_y``, ``M_x`` over DM's condyle spacing (measured from
  DM's contact meshes), as stage 2 does; the stage-1 ``|JR|`` for reference;
- medial share and medial / lateral force at each peak;
- contact equilibrium: frames not converged, max force / moment residual;
- pelvis residual actuators of static optimisation (``reserve_pelvis_t{x,y,z}`` [N],
  ``reserve_pelvis_{tilt,list,rotation}`` [N m], the SO force file of the run's cache):
  max ``|F|``, ``|M|`` over the right stance (heel strike to toe-off from the right foot's
  plate, 20 N) and over 20 % of the cycle to toe-off (after the double support that is off
  the plates in og3–og9, docs/msk.md);
- knee flexion range in stance (``knee_angle_r``);
- DM's fluoroscopy (:func:`kneetribo.msk.knee.contact_split.fluoroscopy_comparison`; the solved
  implant pose of the contact step's ``contact.npz``): RMS of AP translation, IE, VV and
  flexion, with and without the mean offset, sampled at the same % of the cycle; and matched
  by knee flexion (each frame against the fluoroscopy sample of closest flexion within
  ±15 % of the cycle).

Run (2 shared cores: ~80 s per trial from an empty cache)::

    PYTHONPATH=src KNEETRIBO_DATA=/work/shared/data MPLBACKEND=Agg OPENBLAS_NUM_THREADS=1 \\
        python benchmarks/validation/dm_overground.py --out OUT [--trials og1 og3] \\
        [--knee-option "--knee-split contact"]

``--knee-option`` (a string, split like a shell command; repeatable) goes verbatim to
``kneetribo msk``; default: ``--knee-split contact``, or ``--knee force-dependent`` when the
command has that option instead (read from ``kneetribo msk --help``). Writes
``OUT/dm_overground.json`` (with the machine header under ``"machine"``) and
``OUT/dm_overground.md``; each trial's stage-1 output in ``OUT/<trial>/`` (log
``OUT/<trial>/msk.log``). Failures are recorded, not hidden. ``--json``: the progress lines on
stderr and the whole result (``dm_overground.json``'s object) on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

TRIALS = ("og1", "og3", "og4", "og5", "og6", "og7", "og9")
MISSING = ("og2", "og8")
MASS_KG = 70.0
CLI = [sys.executable, "-c", "from kneetribo.cli.main import cli; cli()", "msk"]
PHASE_WINDOW_PERCENT = 15.0


def data_root() -> Path:
    return Path(os.environ.get("KNEETRIBO_DATA", "/work/shared/data"))


def default_knee_option() -> list[str]:
    """``--knee-split contact`` or, after the rename, ``--knee force-dependent``."""
    text = subprocess.run([*CLI, "--help"], capture_output=True, text=True).stdout
    if re.search(r"--knee\s+\[?[^\n]*force-dependent", text):
        return ["--knee", "force-dependent"]
    if "--knee-split" in text:
        return ["--knee-split", "contact"]
    raise SystemExit("kneetribo msk has neither --knee-split nor --knee force-dependent")


# --------------------------------------------------------------------------------------------
# one trial
# --------------------------------------------------------------------------------------------


def run_trial(trial: str, out: Path, knee_option: list[str]) -> dict:
    """``kneetribo msk`` on one trial; the log in ``out/msk.log``."""
    m = data_root() / "grand-challenge-dm" / "motion"
    trc = m / f"DM_ngait_{trial}_new.trc"
    xml = m / f"DM_ngait_{trial}_external_loads.xml"
    grf = m / f"DM_ngait_{trial}_grf.sto"
    cmd = [*CLI, str(trc), "--external-loads", str(xml), "--grf", str(grf),
           "--mass", f"{MASS_KG:g}", "--side", "right", *knee_option, "--out", str(out)]
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(out / "msk.log", "w") as log:
        rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode
    seconds = time.perf_counter() - t0
    summaries = sorted(out.glob(f"DM_ngait_{trial}_new_right_summary.json"))
    summary = json.loads(summaries[0].read_text()) if summaries and rc == 0 else None
    return {"command": "kneetribo msk " + " ".join(shlex.quote(c) for c in cmd[len(CLI):]),
            "returncode": rc, "wall_s": seconds, "summary": summary,
            "trc": trc, "xml": xml, "grf": grf}


def existing_run(trial: str, out: Path, before: dict) -> dict:
    """The outputs of an earlier :func:`run_trial` (``--no-run``)."""
    m = data_root() / "grand-challenge-dm" / "motion"
    path = out / f"DM_ngait_{trial}_new_right_summary.json"
    return {"command": before.get("command", "(not rerun)"),
            "returncode": before.get("returncode", 0 if path.is_file() else None),
            "wall_s": before.get("wall_s", float("nan")),
            "summary": json.loads(path.read_text()) if path.is_file() else None,
            "trc": m / f"DM_ngait_{trial}_new.trc",
            "xml": m / f"DM_ngait_{trial}_external_loads.xml",
            "grf": m / f"DM_ngait_{trial}_grf.sto"}


def so_force_file(out: Path) -> Path | None:
    """The SO force file of the run (the ``so`` step's folder from the log)."""
    log = (out / "msk.log").read_text(errors="replace")
    found = re.findall(r"\[kneetribo msk\] so\s+\S.*?→\s*(\S+)", log)
    folders = [Path(f) for f in found] or sorted((out / "cache").glob("so-*"))
    for folder in reversed(folders):
        p = folder / "so_StaticOptimization_force.sto"
        if p.is_file():
            return p
    return None


def right_stance(xml: Path, grf: Path, cycle: tuple[float, float]) -> dict:
    """Heel strike and toe-off of the right foot's plate contact starting the cycle."""
    from kneetribo.io.external_loads import read_external_loads
    from kneetribo.io.sto import read_sto
    from kneetribo.msk.gait_cycles import contact_phases

    loads = read_external_loads(xml)
    table = read_sto(grf)
    forces = [f for f in loads.forces if f.applied_to_body in ("calcn_r", "toes_r", "talus_r")]
    fy = np.sum([table.column(f.columns("force")[1]) for f in forces], axis=0)
    phases = contact_phases(table.time_s, fy)
    a, b = cycle
    for on, off in zip(phases.on_s, phases.off_s, strict=True):
        start = table.time_s[0] if np.isnan(on) else on
        if abs(start - a) < 0.05 and np.isfinite(off):
            return {"heel_strike_s": float(start), "toe_off_s": float(off),
                    "toe_off_percent": float(100.0 * (off - a) / (b - a))}
    return {"heel_strike_s": a, "toe_off_s": None, "toe_off_percent": None}


def pelvis_residuals(so_file: Path | None, cycle, stance, bw: float) -> dict:
    """Max |F|, |M| of SO's pelvis residual actuators over stance and over 20 %–toe-off."""
    if so_file is None or stance["toe_off_s"] is None:
        return {"available": False}
    from kneetribo.io.sto import read_sto

    so = read_sto(so_file)
    f = np.linalg.norm(np.column_stack([so.column(f"reserve_pelvis_t{a}") for a in "xyz"]),
                       axis=1)
    m = np.linalg.norm(np.column_stack([so.column(f"reserve_pelvis_{a}")
                                        for a in ("tilt", "list", "rotation")]), axis=1)
    a, b = cycle
    t = so.time_s
    out = {"available": True, "file": str(so_file)}
    for name, start in (("stance", a), ("from20", a + 0.2 * (b - a))):
        sel = (t >= start - 1e-9) & (t <= stance["toe_off_s"] + 1e-9)
        out[name] = {"max_F_N": float(f[sel].max()), "max_F_pct_bw": 100 * float(f[sel].max()) / bw,
                     "max_M_Nm": float(m[sel].max()), "frames": int(sel.sum())}
    return out


def contact_cycle_for(out: Path, time_s: np.ndarray):
    """The contact step's ``ContactSplitCycle`` of this cycle (matched by its times)."""
    from kneetribo.msk.knee.contact_step import load_contact_cycle

    for p in sorted((out / "cache").glob("contact-*/contact.npz")):
        split = load_contact_cycle(p)
        if len(split.time_s) == len(time_s) and np.allclose(split.time_s, time_s, atol=1e-9):
            return split
    return None


def flexion_matched(cmp_: dict) -> dict:
    """RMS with each frame compared against the fluoroscopy sample of closest flexion within
    ±PHASE_WINDOW_PERCENT of the cycle (the fluoroscopy resampled to 0.5 % steps)."""
    fl_path = data_root() / "grand-challenge-dm" / "fluoroscopy" / "fluoroscopic_gait_data.sto"
    d = np.loadtxt(fl_path, skiprows=5)
    pc_f = np.arange(0.0, 100.0 + 1e-9, 0.5)
    names = ("ap_m", "sup_m", "ml_m", "vv_rad", "ie_rad", "flex_rad")
    fl = {k: np.interp(pc_f, d[:, 0], d[:, j]) for j, k in enumerate(names, start=1)}
    pc, model = cmp_["percent"], cmp_["model"]
    picked = []
    for i, p in enumerate(pc):
        # periodic distance in % of the cycle
        dist = np.abs((pc_f - p + 50.0) % 100.0 - 50.0)
        cand = np.flatnonzero(dist <= PHASE_WINDOW_PERCENT)
        picked.append(cand[np.argmin(np.abs(fl["flex_rad"][cand] - model["flex_rad"][i]))])
    picked = np.asarray(picked)
    out = {"phase_window_percent": PHASE_WINDOW_PERCENT}
    for k in ("ap_m", "ie_rad", "vv_rad", "flex_rad"):
        diff = model[k] - fl[k][picked]
        out[f"rms_{k}"] = float(np.sqrt(np.mean(diff ** 2)))
        out[f"rms_{k}_offset_removed"] = float(np.std(diff))
        out[f"mean_diff_{k}"] = float(np.mean(diff))
    return out


def _peak_block(pct, total, medial, lateral, bw) -> dict:
    from kneetribo.msk.gait_cycles import stance_peaks

    peaks = stance_peaks(pct, total)
    block = {"peaks": peaks.as_dict()}
    for name in ("peak1", "peak2", "trough"):
        i = peaks.index(name)
        if i is None:
            block[name] = None
            continue
        block[name] = {"percent": float(pct[i]), "total_N": float(total[i]),
                       "total_bw": float(total[i] / bw), "medial_N": None, "lateral_N": None,
                       "medial_share": None}
        if medial is not None:
            s = medial[i] + lateral[i]
            block[name].update(medial_N=float(medial[i]), lateral_N=float(lateral[i]),
                               medial_share=float(medial[i] / s) if s > 0 else None)
    for name in ("peak1", "peak2", "min_between"):  # clear or not
        w = block["peaks"][name]
        w["value_bw"] = w["value"] / bw
    return block


def analyse_cycle(nc: Path, out: Path, run: dict, spacing_m: float) -> dict:
    import xarray as xr

    from kneetribo.msk.gait_cycles import body_weight_n
    from kneetribo.msk.knee.contact_split import fluoroscopy_comparison
    from kneetribo.physics.load_split import split_medial_lateral

    with xr.open_dataset(nc) as ds:
        ds = ds.load()
    bw = body_weight_n(float(ds.attrs["mass_kg"]))
    pct = ds["percent"].values
    cycle = (float(ds.attrs["cycle_start_s"]), float(ds.attrs["cycle_end_s"]))
    row = {"file": str(nc), "cycle": int(ds.attrs["cycle"]), "cycle_s": list(cycle),
           "body_weight_N": bw, "knee_split_attr": str(ds.attrs.get("knee_split", ""))}
    jr = ds["knee_force_total"].values
    row["jr"] = _peak_block(pct, jr, None, None, bw)
    fb = split_medial_lateral(ds["knee_force_y"].values, ds["knee_moment_x"].values,
                              spacing_m, str(ds.attrs["side"]))
    row["free_body"] = _peak_block(pct, fb.medial_N + fb.lateral_N, fb.medial_N,
                                   fb.lateral_N, bw)
    row["free_body"]["condyle_spacing_m"] = spacing_m
    has_contact = "contact_force_medial_x_N" in ds
    if has_contact:
        mag = {c: np.linalg.norm(np.column_stack(
            [ds[f"contact_force_{c}_{a}_N"].values for a in "xyz"]), axis=1)
            for c in ("medial", "lateral")}
        row["contact"] = _peak_block(pct, mag["medial"] + mag["lateral"], mag["medial"],
                                     mag["lateral"], bw)
        conv = ds["contact_converged"].values > 0.5
        row["contact"]["frames"] = int(conv.size)
        row["contact"]["not_converged"] = int((~conv).sum())
        row["contact"]["failed_frames"] = json.loads(ds.attrs.get("contact_failed_frames", "[]"))
        row["contact"]["max_force_residual_N"] = float(ds["contact_force_residual_N"].max())
        row["contact"]["max_moment_residual_Nm"] = float(ds["contact_moment_residual_Nm"].max())
    stance = right_stance(run["xml"], run["grf"], cycle)
    row["stance"] = stance
    row["pelvis_residual"] = pelvis_residuals(so_force_file(out), cycle, stance, bw)
    flex = np.degrees(ds["knee_angle_r"].values)
    if stance["toe_off_percent"] is not None:
        sel = pct <= stance["toe_off_percent"]
        early = pct <= 35.0  # the loading-response flexion (stance's max is at toe-off)
        row["stance_flexion_deg"] = {"min": float(flex[sel].min()), "max": float(flex[sel].max()),
                                     "max_0_35_percent": float(flex[early].max())}
    row["flexion_deg"] = {"min": float(flex.min()), "max": float(flex.max())}
    fl = data_root() / "grand-challenge-dm" / "fluoroscopy" / "fluoroscopic_gait_data.sto"
    split = contact_cycle_for(out, ds["time_s"].values) if has_contact else None
    if split is not None and fl.is_file():
        cmp_ = fluoroscopy_comparison(split, fl, percent=pct)
        row["fluoroscopy"] = {k: v for k, v in cmp_.items() if k.startswith(("rms", "mean"))}
        row["fluoroscopy"]["fluoroscopy_flexion_deg"] = {
            "min": float(np.degrees(-cmp_["fluoroscopy"]["flex_rad"]).min()),
            "max": float(np.degrees(-cmp_["fluoroscopy"]["flex_rad"]).max())}
        row["fluoroscopy_flexion_matched"] = flexion_matched(cmp_)
    return row


# --------------------------------------------------------------------------------------------
# table
# --------------------------------------------------------------------------------------------


def _f(x, fmt="{:.2f}"):
    return "—" if x is None else fmt.format(x)


def _knee_cells(block) -> list[str]:
    if block is None:
        return ["n/a"] * 5
    cells = []
    for name in ("peak1", "trough", "peak2"):
        b = block[name]
        if b is None:
            w = block["peaks"].get(name) if name != "trough" else None
            cells.append("—" + (f" ({w['value_bw']:.2f} @ {w['percent']:.0f} %, no peak)"
                                if w else ""))
        else:
            cells.append(f"{b['total_bw']:.2f} @ {b['percent']:.0f} %")
    for name in ("peak1", "peak2"):
        b = block[name]
        cells.append("—" if b is None or b["medial_share"] is None else
                     f"{b['medial_share']:.2f} ({b['medial_N']:.0f} / {b['lateral_N']:.0f})")
    return cells


def markdown(result: dict) -> str:
    lines = [f"DM overground, `{result['knee_option']}`, mass {MASS_KG:g} kg "
             f"(BW = {result['body_weight_N']:.1f} N); og2 and og8 are not in the data.", ""]
    head = ("| trial | cycle [s] | knee | 1st peak [BW] | trough [BW] | 2nd peak [BW] | "
            "medial share 1st (med / lat [N]) | medial share 2nd (med / lat [N]) |")
    lines += [head, "|" + " --- |" * 8]
    for t in result["trials"]:
        if not t.get("cycles"):
            lines.append(f"| {t['trial']} | failed (rc {t['returncode']}) | | | | | | |")
            continue
        for c in t["cycles"]:
            span = f"{c['cycle_s'][0]:.3f}–{c['cycle_s'][1]:.3f}"
            for knee, label in (("contact", "force-dependent"), ("free_body", "free body")):
                if knee not in c:
                    continue
                lines.append(f"| {t['trial']} c{c['cycle']} | {span} | {label} | "
                             + " | ".join(_knee_cells(c[knee])) + " |")
            jr = c["jr"]
            lines.append(f"| {t['trial']} c{c['cycle']} | {span} | stage-1 \\|JR\\| | "
                         + " | ".join(_knee_cells(jr)[:3]) + " | | |")
    lines += ["", "| trial | contact frames not converged | max residual F [N] / M [N m] | "
              "pelvis residual max \\|F\\| stance [N] (% BW) | from 20 % [N] (% BW) | "
              "max \\|M\\| stance / from 20 % [N m] | toe-off [%] | "
              "stance flexion (max 0–35 %) [°] | wall time [s] (contact step) |",
              "|" + " --- |" * 9]
    for t in result["trials"]:
        for c in t.get("cycles", []):
            k = c.get("contact", {})
            pr = c["pelvis_residual"]
            st = c["stance"]
            fx = c.get("stance_flexion_deg")
            steps = (t.get("summary_steps") or {})
            cells = [
                f"{t['trial']} c{c['cycle']}",
                f"{k.get('not_converged', 'n/a')} / {k.get('frames', 'n/a')}",
                f"{_f(k.get('max_force_residual_N'))} / "
                f"{_f(k.get('max_moment_residual_Nm'), '{:.3f}')}",
                (f"{pr['stance']['max_F_N']:.0f} ({pr['stance']['max_F_pct_bw']:.1f} %)"
                 if pr.get("available") else "n/a"),
                (f"{pr['from20']['max_F_N']:.0f} ({pr['from20']['max_F_pct_bw']:.1f} %)"
                 if pr.get("available") else "n/a"),
                (f"{pr['stance']['max_M_Nm']:.0f} / {pr['from20']['max_M_Nm']:.0f}"
                 if pr.get("available") else "n/a"),
                _f(st.get("toe_off_percent"), "{:.0f}"),
                (f"{fx['min']:.1f}–{fx['max']:.1f} ({fx['max_0_35_percent']:.1f})"
                 if fx else "n/a"),
                f"{t['wall_s']:.0f} ({_f(steps.get('contact'), '{:.0f}')})",
            ]
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Fluoroscopy (RMS over the cycle; offset removed in brackets; matched by % of "
              "the cycle, and by flexion within ±15 % of the cycle):", "",
              "| trial | AP [mm] | IE [°] | VV [°] | flexion [°] | by flexion: AP [mm] | IE [°] | "
              "VV [°] | flexion [°] | cycle flexion IK / fluoroscopy [°] |",
              "|" + " --- |" * 10]
    for t in result["trials"]:
        for c in t.get("cycles", []):
            f = c.get("fluoroscopy")
            if f is None:
                lines.append(f"| {t['trial']} c{c['cycle']} | n/a | | | | | | | | |")
                continue
            g = c["fluoroscopy_flexion_matched"]

            def cell(d, k, s):
                return f"{s * d[f'rms_{k}']:.1f} ({s * d[f'rms_{k}_offset_removed']:.1f})"

            deg = float(np.degrees(1.0))
            fx, ff = c["flexion_deg"], f["fluoroscopy_flexion_deg"]
            lines.append("| " + " | ".join([
                f"{t['trial']} c{c['cycle']}", cell(f, "ap_m", 1e3), cell(f, "ie_rad", deg),
                cell(f, "vv_rad", deg), cell(f, "flex_rad", deg), cell(g, "ap_m", 1e3),
                cell(g, "ie_rad", deg), cell(g, "vv_rad", deg), cell(g, "flex_rad", deg),
                f"{fx['min']:.1f}–{fx['max']:.1f} / {ff['min']:.1f}–{ff['max']:.1f}"]) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--trials", nargs="+", default=list(TRIALS))
    ap.add_argument("--knee-option", action="append", default=None,
                    help='extra `kneetribo msk` arguments, e.g. "--knee-split contact"')
    ap.add_argument("--no-run", action="store_true",
                    help="only tabulate the outputs already in OUT/<trial> (the wall times "
                         "and commands of OUT/dm_overground.json are kept)")
    harness.add_json_flag(ap, help="progress on stderr; the result (one JSON object) on stdout")
    args = ap.parse_args()
    log = sys.stderr if args.json else sys.stdout
    if not args.json:
        harness.print_header()
    knee_option = ([a for s in args.knee_option for a in shlex.split(s)]
                   if args.knee_option else default_knee_option())
    for t in args.trials:
        if t in MISSING:
            raise SystemExit(f"{t} is not in the data (DM overground: {', '.join(TRIALS)})")
    out = args.out
    out.mkdir(parents=True, exist_ok=True)

    from kneetribo.msk.gait_cycles import body_weight_n
    from kneetribo.stages.implant import ImplantGeometry

    implant = data_root() / "grand-challenge-dm" / "implant"
    spacing = ImplantGeometry.from_stl(implant / "femoral_component_contact.stl",
                                       implant / "tibial_insert_contact.stl",
                                       side="right").condyle_spacing_m
    result = {"knee_option": " ".join(knee_option), "mass_kg": MASS_KG,
              "body_weight_N": body_weight_n(MASS_KG), "missing_trials": list(MISSING),
              "condyle_spacing_m": spacing, "python": sys.executable,
              "peak_definition": (
                  "kneetribo.msk.gait_cycles.stance_peaks on the 101 points of the cycle "
                  "file: first peak = highest local maximum in 0-35 %, second in 35-65 % of "
                  "the cycle; clear if it rises >= 3 % of the larger peak above the trough "
                  "(the minimum between the two); no trough without two clear peaks"),
              "trials": []}
    print(f"kneetribo msk … {result['knee_option']}  ({len(args.trials)} trials → {out})",
          file=log, flush=True)
    before = {}
    if args.no_run and (out / "dm_overground.json").is_file():
        before = {t["trial"]: t for t in
                  json.loads((out / "dm_overground.json").read_text())["trials"]}
    for trial in args.trials:
        if args.no_run:
            run = existing_run(trial, out / trial, before.get(trial, {}))
        else:
            run = run_trial(trial, out / trial, knee_option)
        entry = {"trial": trial, "command": run["command"], "returncode": run["returncode"],
                 "wall_s": run["wall_s"], "cycles": []}
        summary = run["summary"]
        line = f"{trial}: rc {run['returncode']}, {run['wall_s']:.0f} s"
        if summary is not None:
            entry["summary_steps"] = summary.get("step_seconds")
            entry["cache_hits"] = summary.get("cache_hits")
            entry["notes"] = summary.get("notes")
            entry["so_failed_times_s"] = summary.get("so_failed_times_s")
            entry["so_retried_times_s"] = summary.get("so_retried_times_s")
            entry["marker_rms_mm_mean"] = 1e3 * summary["marker_rms_m"]["mean"]
            entry["marker_max_mm"] = 1e3 * summary["marker_max_m"]["max"]
            for nc in sorted((out / trial).glob(f"DM_ngait_{trial}_new_right_cycle*.nc")):
                try:
                    entry["cycles"].append(analyse_cycle(nc, out / trial, run, spacing))
                except Exception as exc:  # recorded, the other trials go on
                    entry.setdefault("errors", []).append(f"{nc.name}: {exc!r}")
            for c in entry["cycles"]:
                k = c.get("contact") or c["free_body"]
                p1, p2, tr = (k.get(n) for n in ("peak1", "peak2", "trough"))
                line += (f"; c{c['cycle']} peaks {_f(p1 and p1['total_bw'])} / "
                         f"{_f(p2 and p2['total_bw'])} BW, trough {_f(tr and tr['total_bw'])}"
                         f", medial share {_f(p1 and p1['medial_share'])}, not converged "
                         f"{k.get('not_converged', 'n/a')}")
        else:
            line += " — failed, see " + str(out / trial / "msk.log")
        print(line, file=log, flush=True)
        result["trials"].append(entry)
        (out / "dm_overground.json").write_text(
            json.dumps(harness.with_header(result), indent=1, default=float))
        (out / "dm_overground.md").write_text(markdown(result))
    print(f"wrote {out / 'dm_overground.json'} and {out / 'dm_overground.md'}", file=log)
    if args.json:
        harness.print_json(result, indent=1, default=float)


if __name__ == "__main__":
    main()
