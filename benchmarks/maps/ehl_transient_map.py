"""Robustness map of the transient EHL solver at its defaults: does every run complete?

Run ``python benchmarks/maps/ehl_transient_map.py [--json]``. Knee pair (R = 0.1102 m,
E' = 1.669 GPa, eta = 0.1 Pa s), smooth and rough (sigma = 1.95 um, calibrated asperities),
default ``SolverSettings()`` (the 201-node core grid on [-4, 4]) and ``TimeSettings()``:

* ``approach``: for each Moes M in {1, 10, 100, 1000, 10000} and u_m in {0.5 mm/s, 5 mm/s,
  0.05 m/s, 0.5 m/s} at constant load w = M sqrt(2U) E'R, a run from rest at three times
  Moes' central film (``initial_separation_m``) over 40 Hertz half-widths of entrainment
  (40 a/u): a squeeze into the steady film. Reported: completed or the stop status, steps,
  wall time, and the final central film over the steady solve's (``solve_steady`` on its
  graded grid).
* ``load ramp``: w from 10 N/m to 300 kN/m and back (half-sine squared, 1 s) at u_m = 5 and
  50 mm/s.
* ``reversal``: u_m = u0 cos(2 pi t / 1 s), u0 = 50 mm/s, at w = 1, 35 and 300 kN/m (two
  passes through pure squeeze).

Runs use ``solve_transient``'s default ``refine_on_stall``: a stalled run is repeated on 401
and then 801 nodes (the final node count is reported).

Wall times are of one run on the shared machine. Results: docs/solver.md ("Transient
robustness map").
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

R, E_REDUCED, ETA, SIGMA = 0.1102, 1.669e9, 0.1, 1.95e-6
MOES_LOADS = (1.0, 10.0, 100.0, 1000.0, 10000.0)
SPEEDS = (5e-4, 5e-3, 5e-2, 0.5)
APPROACH_HALF_WIDTHS = 40.0
APPROACH_FILM_FACTOR = 3.0
#: The issue's range of loads per length (a knee compartment: up to ~3 kN on ~10 mm)
KNEE_LOAD_LIMIT = 300e3


def _contacts():
    from kneetribo.parameters import asperity_set
    from kneetribo.solvers.ehl.contact import LineContact

    return {
        "smooth": LineContact(R, E_REDUCED, ETA),
        "rough": LineContact(R, E_REDUCED, ETA, SIGMA, asperity_set("calibrated-marian2023")),
    }


#: ``--grid``: the transient grid of every run (None: the settings' default)
GRID = None


def _run(contact, t, w, u, **kwargs) -> dict:
    import numpy as np

    from kneetribo.errors import ConvergenceError
    from kneetribo.solvers.ehl.contact import SolverSettings
    from kneetribo.solvers.ehl.transient import solve_transient

    if GRID is not None:
        kwargs["settings"] = SolverSettings(grid=GRID)
    start = time.perf_counter()
    try:
        sol = solve_transient(contact, t, w, u, **kwargs)
        status = "completed"
    except ConvergenceError as exc:
        sol, status = exc.partial, f"stopped: {str(exc)[:90]}"
    except (ValueError, FloatingPointError) as exc:
        return {"status": f"error: {exc}"[:120], "wall_s": time.perf_counter() - start}
    out = {"status": status, "wall_s": time.perf_counter() - start}
    if sol is not None:
        out.update(
            steps=int(sol.time_s.size - 1),
            t_end_s=float(sol.time_s[-1]),
            central_film_end_m=float(sol.summary.central_film_thickness_m[-1]),
            min_film_m=float(np.nanmin(sol.summary.min_film_thickness_m)),
            nodes=int(sol.settings.nodes),
        )
    return out


def approach_map() -> list[dict]:
    from kneetribo.errors import ConvergenceError
    from kneetribo.physics import film_thickness
    from kneetribo.physics.hertz import hertz_line_contact
    from kneetribo.solvers.ehl.steady import solve_steady

    rows = []
    for name, contact in _contacts().items():
        for m in MOES_LOADS:
            for u in SPEEDS:
                two_u = ETA * 2.0 * u / (E_REDUCED * R)
                w = m * math.sqrt(two_u) * E_REDUCED * R
                h_moes = film_thickness.moes_central_film_thickness_m(w, u, ETA, R, E_REDUCED)
                h_start = APPROACH_FILM_FACTOR * max(h_moes, SIGMA if name == "rough" else 0.0)
                span = APPROACH_HALF_WIDTHS * hertz_line_contact(w, R, E_REDUCED).half_width_m / u
                row = {"surface": name, "M": m, "u_m_per_s": u, "w_N_per_m": w}
                row.update(_run(contact, [0.0, span], [w, w], [u, u], initial_separation_m=h_start))
                try:
                    steady = solve_steady(contact, w, u)
                    hc = float(steady.summary.central_film_thickness_m)
                    if "central_film_end_m" in row:
                        row["central_over_steady"] = row["central_film_end_m"] / hc
                except ConvergenceError as exc:
                    row["steady"] = str(exc)[:80]
                rows.append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
    return rows


def sweeps() -> list[dict]:
    import numpy as np

    rows = []
    t = np.linspace(0.0, 1.0, 201)
    for name, contact in _contacts().items():
        for u in (5e-3, 5e-2):
            w = 10.0 + (300e3 - 10.0) * np.sin(np.pi * t) ** 2
            row = {"surface": name, "case": f"load ramp 10 N/m - 300 kN/m at {u} m/s"}
            row.update(_run(contact, t, w, np.full_like(t, u)))
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
        for w0 in (1e3, 35e3, 300e3):
            u = 0.05 * np.cos(2.0 * np.pi * t)
            row = {"surface": name, "case": f"reversal u0 = 0.05 m/s at {w0:g} N/m"}
            row.update(_run(contact, t, np.full_like(t, w0), u))
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_json_flag(parser)
    parser.add_argument("--grid", default=None, help="transient grid (default: the settings')")
    args = parser.parse_args(argv)
    global GRID
    GRID = args.grid
    start = time.perf_counter()
    out = {"approach": approach_map(), "sweeps": sweeps()}
    out["wall_s"] = time.perf_counter() - start
    if args.json:
        harness.print_json(out, indent=1)
        return 0
    harness.print_header()
    for surface in ("smooth", "rough"):
        print(
            f"\napproach from 3x Moes' film, {surface}: status, nodes, steps, "
            "final h_c / steady h_c"
        )
        print("| M | " + " | ".join(f"u = {u:g} m/s" for u in SPEEDS) + " |")
        print("|---" * (len(SPEEDS) + 1) + "|")
        for m in MOES_LOADS:
            cells = []
            for r in out["approach"]:
                if r["surface"] == surface and r["M"] == m:
                    ok = "ok" if r["status"] == "completed" else "stopped"
                    ratio = r.get("central_over_steady", float("nan"))
                    beyond = "*" if r["w_N_per_m"] > KNEE_LOAD_LIMIT else ""
                    cells.append(
                        f"{ok}{beyond}, {r.get('nodes', 0)} n, {r.get('steps', 0)}, {ratio:.4f}"
                    )
            print(f"| {m:g} | " + " | ".join(cells) + " |")
    print(f"* w > {KNEE_LOAD_LIMIT:g} N/m (beyond the knee's loads)")
    print("\nsweeps: status, steps, smallest film, wall")
    for r in out["sweeps"]:
        print(
            f"  {r['surface']:6s} {r['case']}: {r['status'][:60]}, {r.get('nodes', 0)} nodes, "
            f"{r.get('steps', 0)} steps, "
            f"h_min {r.get('min_film_m', float('nan')):.3g} m, {r['wall_s']:.1f} s"
        )
    print(f"total wall {out['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
