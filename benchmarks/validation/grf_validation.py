"""Validation of the GRF prediction against DM's force plates (overground trials).

For every DM overground trial: the pipeline is run twice on the right knee, with the
measured plates and with ground reactions predicted from the kinematics
(``run_msk(trial, PredictedGrf())``); every stance of either foot that a plate covers is
compared (vertical, anterior–posterior, medial–lateral force: Pearson r, RMSE and peak
error in % body weight; centre-of-pressure error), and the knee-force peaks of the two runs
are compared cycle by cycle.

Both GRFs are compared as inverse dynamics sees them: low-passed at the pipeline's 6 Hz.

Run (about 2 min per trial on 2 cores, niced; the step cache makes reruns fast)::

    KNEETRIBO_DATA=/path/to/data nice -n 10 python benchmarks/validation/grf_validation.py \
        --out out/grf_validation [--trials og1 og3] [--no-knee]

Writes ``grf_validation.json`` (with the machine header under ``"machine"``),
``grf_validation.md`` (the tables of docs/grf.md) and one figure per force component into
``--out``, and prints the tables; ``--json``: the progress on stderr and
``grf_validation.json``'s object on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from kneetribo.data import data_root
from kneetribo.io.external_loads import read_external_loads
from kneetribo.io.sto import Table, read_sto
from kneetribo.io.trc import read_trc
from kneetribo.msk import gait_cycles as gc
from kneetribo.msk.pipeline import (
    MeasuredGrf,
    MskSettings,
    PredictedGrf,
    TrialInputs,
    run_grf_prediction,
    run_msk,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

TRIALS = ("og1", "og3", "og4", "og5", "og6", "og7", "og9")
MASS_KG = 70.0
#: A stance is where the foot's vertical force exceeds this [N] (the pipeline's threshold).
STANCE_N = 20.0
#: Centre-of-pressure error only where the measured vertical force exceeds this [BW]
#: (the CoP is ill-defined under small loads).
COP_MIN_BW = 0.1


def _lowpass(time_s: np.ndarray, values: np.ndarray, cutoff_hz: float = 6.0) -> np.ndarray:
    from scipy.signal import butter, filtfilt

    rate = 1.0 / float(np.median(np.diff(time_s)))
    b, a = butter(2, cutoff_hz / (0.5 * rate))
    return filtfilt(b, a, values, axis=0)


def foot_wrench(table: Table, xml: Path, foot: str) -> tuple[np.ndarray, np.ndarray]:
    """Force (n, 3) [N] and CoP (n, 3) [m] of one foot, summed over its plates."""
    spec = read_external_loads(xml)
    forces = [f for f in spec.forces if f.applied_to_body == f"calcn_{foot}"]
    force = np.zeros((table.time_s.size, 3))
    moment_y = np.zeros((table.time_s.size, 2))  # force-weighted CoP sums (x, z)
    for f in forces:
        v = np.column_stack([table.column(c) for c in f.columns("force")])
        p = np.column_stack([table.column(c) for c in f.columns("point")])
        force += v
        moment_y += v[:, [1]] * p[:, [0, 2]]
    cop = np.full((table.time_s.size, 3), np.nan)
    loaded = force[:, 1] > STANCE_N
    cop[loaded, 0] = moment_y[loaded, 0] / force[loaded, 1]
    cop[loaded, 2] = moment_y[loaded, 1] / force[loaded, 1]
    return force, cop


def intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [a, b) where ``mask`` is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def compare_trial(
    trial: str,
    out: Path,
    cache: Path,
    knee: bool,
    *,
    files: tuple[Path, Path, Path] | None = None,
    mass_kg: float = MASS_KG,
    static: Path | None = None,
) -> dict:
    """Predicted vs measured GRF for one trial (and the knee peaks of both runs).

    ``files`` = (trc, ExternalLoads XML, plate data); default: DM's trial ``trial``.
    """
    if files is None:
        motion = data_root() / "grand-challenge-dm" / "motion"
        files = (
            motion / f"DM_ngait_{trial}_new.trc",
            motion / f"DM_ngait_{trial}_external_loads.xml",
            motion / f"DM_ngait_{trial}_grf.sto",
        )
    trc, xml, sto = files
    bw = gc.body_weight_n(mass_kg)
    subject = TrialInputs(trc, mass_kg, static_trc=static)
    quiet = dict(progress=lambda _: None, cache_dir=cache)
    start = time.perf_counter()
    only = run_grf_prediction(
        subject,
        cache_dir=cache or out / f"{trial}_predicted" / "cache",
        progress=lambda _: None,
    )
    predict_s = time.perf_counter() - start
    predicted = read_sto(only.grf_file)
    measured = read_sto(sto)
    t = predicted.time_s
    markers = read_trc(trc)
    pelvis = np.nanmean(
        np.stack([markers.marker(n) for n in markers.marker_names if "sis" in n.lower()]), axis=0
    )
    ap_axis = int(np.argmax(np.abs(np.nanmean(np.diff(pelvis, axis=0), axis=0))[[0, 2]])) * 2
    ml_axis = 2 - ap_axis
    stances = []
    curves = {}
    for foot in ("r", "l"):
        f_m, cop_m = foot_wrench(measured, xml, foot)
        f_m = _lowpass(measured.time_s, f_m)
        f_m = np.column_stack([np.interp(t, measured.time_s, c) for c in f_m.T])
        cop_m = np.column_stack([np.interp(t, measured.time_s, c) for c in cop_m.T])
        f_p = _lowpass(
            t, np.column_stack([predicted.column(f"ground_force_{foot}_v{a}") for a in "xyz"])
        )
        cop_p = np.column_stack([predicted.column(f"ground_force_{foot}_p{a}") for a in "xyz"])
        curves[foot] = (f_p, f_m)
        in_plate = intervals(f_m[:, 1] > STANCE_N)
        in_pred = intervals(f_p[:, 1] > STANCE_N)
        for a, b in in_plate:
            # The plate must see the whole stance: it starts and ends inside the predicted
            # record, and lasts as long as the predicted stance it overlaps (a foot partly
            # off the plate shows as a shorter or truncated plate stance).
            overlap = [(c, d) for c, d in in_pred if c < b and d > a]
            if a == 0 or b == t.size or not overlap:
                continue
            c, d = min(overlap[0][0], a), max(overlap[-1][1], b)
            if (b - a) < 0.85 * (d - c) or f_m[a:b, 1].max() < 0.5 * bw:
                continue
            lo, hi = c, d
            # Frames where either foot force is on (union of the measured and predicted
            # stance): timing errors count, the double zeros of swing do not inflate r.
            on = (f_p[lo:hi, 1] > STANCE_N) | (f_m[lo:hi, 1] > STANCE_N)
            row = {"trial": trial, "foot": foot, "t0_s": float(t[a]), "t1_s": float(t[b - 1])}
            for name, j in (("vertical", 1), ("ap", ap_axis), ("ml", ml_axis)):
                p, m = f_p[lo:hi, j][on], f_m[lo:hi, j][on]
                row[f"{name}_r"] = float(np.corrcoef(p, m)[0, 1])
                row[f"{name}_rmse_bw"] = float(np.sqrt(np.mean((p - m) ** 2)) / bw)
                row[f"{name}_peak_err_bw"] = float((np.max(np.abs(p)) - np.max(np.abs(m))) / bw)
            loaded = (f_m[lo:hi, 1] > COP_MIN_BW * bw) & (f_p[lo:hi, 1] > COP_MIN_BW * bw)
            d_cop = np.hypot(*(cop_p[lo:hi][loaded] - cop_m[lo:hi][loaded])[:, [0, 2]].T)
            row["cop_err_mean_m"] = float(np.nanmean(d_cop)) if d_cop.size else float("nan")
            row["cop_err_ap_mean_m"] = float(
                np.nanmean(np.abs(cop_p[lo:hi][loaded, ap_axis] - cop_m[lo:hi][loaded, ap_axis]))
            )
            stances.append(row)
    result = {"trial": trial, "stances": stances, "predict_s": predict_s, "mass_kg": mass_kg}
    result["curves"] = {
        foot: {"time_s": t.tolist(), "pred": p.tolist(), "meas": m.tolist()}
        for foot, (p, m) in curves.items()
    }
    result["axes"] = {"ap": ap_axis, "ml": ml_axis}
    if knee:
        common = dict(settings=MskSettings(side="right"), **quiet)
        start = time.perf_counter()
        meas = run_msk(subject, MeasuredGrf(xml, sto), out_dir=out / f"{trial}_measured", **common)
        pred = run_msk(subject, PredictedGrf(), out_dir=out / f"{trial}_predicted", **common)
        result["knee_s"] = time.perf_counter() - start
        pairs = []
        for k, (a, _) in enumerate(meas.cycles_s):
            match = [i for i, (c, _) in enumerate(pred.cycles_s) if abs(c - a) < 0.1]
            if not match:
                continue
            i = match[0]
            ok1, ok2 = _peaks_without_failed(pred, i)
            ref1, ref2 = _peaks_without_failed(meas, k)
            pairs.append(
                {
                    "so_failed_predicted_s": pred.so_failed_times_s,
                    "so_failed_measured_s": meas.so_failed_times_s,
                    "first_predicted_ok_bw": ok1,
                    "second_predicted_ok_bw": ok2,
                    "first_measured_ok_bw": ref1,
                    "second_measured_ok_bw": ref2,
                    "cycle_measured_s": list(meas.cycles_s[k]),
                    "cycle_predicted_s": list(pred.cycles_s[i]),
                    "first_measured_bw": meas.peak_force_bw_first_half[k],
                    "first_predicted_bw": pred.peak_force_bw_first_half[i],
                    "second_measured_bw": meas.peak_force_bw_second_half[k],
                    "second_predicted_bw": pred.peak_force_bw_second_half[i],
                }
            )
        result["knee"] = pairs
        result["residual_predicted"] = pred.residual_force_n
        result["residual_measured"] = meas.residual_force_n
    return result


def _peaks_without_failed(result, k: int) -> tuple[float, float]:
    """First/second knee-force peaks [BW] of cycle ``k`` without the SO-failed frames.

    Read from the per-cycle CSV (101 points); a point within one frame (1/120 s) of a
    frame the optimiser left unsolved is dropped (its value is the unconverged iterate).
    """
    path = Path(result.outputs[f"cycle{k + 1}"][1])
    data = np.genfromtxt(path, delimiter=",", names=True)[1:]  # second row: units
    t, f, p = data["time_s"], data["knee_force_total_bw"], data["percent"]
    keep = np.ones(t.size, dtype=bool)
    for failed in result.so_failed_times_s:
        keep &= np.abs(t - failed) > 1.0 / 120.0
    first = f[keep & (p <= 35)]
    second = f[keep & (p > 35) & (p <= 65)]
    return float(first.max()), float(second.max())


def _figure(results: list[dict], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for name, label in (
        ("vertical", "vertical"),
        ("ap", "anterior–posterior"),
        ("ml", "medial–lateral"),
    ):
        fig, axes = plt.subplots(len(results), 1, figsize=(8, 1.9 * len(results)), sharey=True)
        axes = np.atleast_1d(axes)
        for ax, res in zip(axes, results, strict=True):
            bw = gc.body_weight_n(res["mass_kg"])
            j = 1 if name == "vertical" else res["axes"][name]
            for foot, colour in (("r", "C0"), ("l", "C1")):
                c = res["curves"][foot]
                t = np.asarray(c["time_s"])
                ax.plot(
                    t, np.asarray(c["meas"])[:, j] / bw, color=colour, lw=1.6, label=f"{foot} plate"
                )
                ax.plot(
                    t,
                    np.asarray(c["pred"])[:, j] / bw,
                    color=colour,
                    lw=1.0,
                    ls="--",
                    label=f"{foot} predicted",
                )
            for s in res["stances"]:
                ax.axvspan(s["t0_s"], s["t1_s"], color="0.9", zorder=0)
            ax.set_ylabel(f"{res['trial']} [BW]")
            ax.grid(alpha=0.3)
        axes[0].legend(ncol=4, fontsize=7, loc="upper right")
        axes[0].set_title(
            f"DM overground: {label} GRF, plate (solid) vs predicted (dashed); "
            "grey: compared stances",
            fontsize=9,
        )
        axes[-1].set_xlabel("time [s]")
        fig.tight_layout()
        path = out / f"grf_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(str(path))
    return paths


def _tables(results: list[dict]) -> str:
    rows = [s for r in results for s in r["stances"]]
    lines = [
        "| trial | foot | stance [s] | vert r | vert RMSE [%BW] | vert peak err [%BW] | AP r | "
        "AP RMSE [%BW] | AP peak err [%BW] | ML r | ML RMSE [%BW] | CoP err mean [mm] "
        "(AP [mm]) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def fmt(s):
        return (
            f"| {s['trial']} | {s['foot']} | {s['t0_s']:.3f}–{s['t1_s']:.3f} | "
            f"{s['vertical_r']:.3f} | {100 * s['vertical_rmse_bw']:.1f} | "
            f"{100 * s['vertical_peak_err_bw']:+.1f} | {s['ap_r']:.3f} | "
            f"{100 * s['ap_rmse_bw']:.1f} | {100 * s['ap_peak_err_bw']:+.1f} | {s['ml_r']:.3f} | "
            f"{100 * s['ml_rmse_bw']:.1f} | {1e3 * s['cop_err_mean_m']:.0f} "
            f"({1e3 * s['cop_err_ap_mean_m']:.0f}) |"
        )

    lines += [fmt(s) for s in rows]
    dm = [s for s in rows if s["trial"].startswith("og")]
    if dm:
        # The mean and worst rows are DM's (other subjects' rows are listed above them).
        mean = {
            k: float(np.mean([s[k] for s in dm])) for k in dm[0] if k.endswith(("_r", "_bw", "_m"))
        }
        mean.update(trial=f"DM mean ({len(dm)})", foot="", t0_s=0.0, t1_s=0.0)
        lines.append(fmt(mean).replace("0.000–0.000", ""))
        worst = {
            "min vertical r": min(s["vertical_r"] for s in dm),
            "max vertical RMSE [%BW]": 100 * max(s["vertical_rmse_bw"] for s in dm),
            "min AP r": min(s["ap_r"] for s in dm),
        }
        lines.append("")
        lines.append("DM worst stance: " + ", ".join(f"{k} {v:.3f}" for k, v in worst.items()))
    knee = [(r["trial"], p) for r in results for p in r.get("knee", [])]
    if knee:
        lines += [
            "",
            "| trial | cycle plate / predicted [s] | 1st peak plate → predicted [BW] | Δ | "
            "2nd peak plate → predicted [BW] | Δ | SO failed frames (plate / predicted) | "
            "Δ 1st / 2nd, 101-point curves without failed frames |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for trial, p in knee:
            d1 = p["first_predicted_bw"] - p["first_measured_bw"]
            d2 = p["second_predicted_bw"] - p["second_measured_bw"]
            lines.append(
                f"| {trial} | {p['cycle_measured_s'][0]:.3f}–{p['cycle_measured_s'][1]:.3f} / "
                f"{p['cycle_predicted_s'][0]:.3f}–{p['cycle_predicted_s'][1]:.3f} | "
                f"{p['first_measured_bw']:.2f} → {p['first_predicted_bw']:.2f} | {d1:+.2f} | "
                f"{p['second_measured_bw']:.2f} → {p['second_predicted_bw']:.2f} | {d2:+.2f} | "
                f"{len(p['so_failed_measured_s'])} / {len(p['so_failed_predicted_s'])} | "
                f"{p['first_predicted_ok_bw'] - p['first_measured_ok_bw']:+.2f} / "
                f"{p['second_predicted_ok_bw'] - p['second_measured_ok_bw']:+.2f} |"
            )
        d1 = [p["first_predicted_bw"] - p["first_measured_bw"] for _, p in knee]
        d2 = [p["second_predicted_bw"] - p["second_measured_bw"] for _, p in knee]
        e1 = [p["first_predicted_ok_bw"] - p["first_measured_ok_bw"] for _, p in knee]
        e2 = [p["second_predicted_ok_bw"] - p["second_measured_ok_bw"] for _, p in knee]
        lines.append(
            f"| mean abs | | | {np.mean(np.abs(d1)):.2f} | | {np.mean(np.abs(d2)):.2f} | | "
            f"{np.mean(np.abs(e1)):.2f} / {np.mean(np.abs(e2)):.2f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    """Run the validation and write JSON, Markdown tables and figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/grf_validation"))
    parser.add_argument("--cache", type=Path, default=None)
    parser.add_argument("--trials", nargs="*", default=list(TRIALS))
    parser.add_argument("--no-knee", action="store_true", help="skip the knee-force runs")
    parser.add_argument(
        "--knee-healthy",
        action="store_true",
        help="also compare the GRF (no knee runs) on knee-healthy overground_17 (73.4 kg, "
        "static trial; a second subject and lab, no toe markers)",
    )
    harness.add_json_flag(
        parser, help="progress on stderr; the results (one JSON object) on stdout"
    )
    args = parser.parse_args()
    log = sys.stderr if args.json else sys.stdout
    if not args.json:
        harness.print_header()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    cache = args.cache or out / "cache"
    results = []
    for trial in args.trials:
        print(f"[grf_validation] {trial}", file=log, flush=True)
        results.append(compare_trial(trial, out, cache, knee=not args.no_knee))
    if args.knee_healthy:
        print("[grf_validation] knee-healthy", file=log, flush=True)
        folder = data_root() / "knee-healthy"
        files = (
            folder / "overground_17.trc",
            folder / "overground_17_ext_loads.xml",
            folder / "overground_17_grf.mot",
        )
        results.append(
            compare_trial(
                "kh17",
                out,
                cache,
                knee=False,
                files=files,
                mass_kg=73.4,  # estimated from the plates (docs/msk.md)
                static=folder / "static1.trc",
            )
        )
    figures = _figure(results, out)
    tables = _tables(results)
    (out / "grf_validation.md").write_text(tables)
    slim = [{k: v for k, v in r.items() if k != "curves"} for r in results]
    (out / "grf_validation.json").write_text(
        json.dumps(harness.with_header({"results": slim, "figures": figures}), indent=1)
    )
    if args.json:
        harness.print_json({"results": slim, "figures": figures}, indent=1)
    else:
        print(tables)


if __name__ == "__main__":
    main()
