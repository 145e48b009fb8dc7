"""Accuracy per node of the cold steady EHL solve against a grid-converged value, over Moes' M.

Run ``python benchmarks/maps/ehl_accuracy.py [--moes 1 10 26 100 1000 10000] [--nodes 201]
[--reference-nodes 401 801 1601] [--json]``.

Knee pair (R = 0.1102 m, E' = 1.669 GPa, eta = 0.1 Pa s), smooth, ``u_m`` = 0.05 m/s; the
load per length is set from M (``w = M sqrt(2U) E'R``, ``2U = eta (u_1 + u_2)/(E'R)``, the
sum velocity of Moes 1992); M = 26 is the issue's knee case (w = 35.3 kN/m). For each M:

* the reference: graded grid on the adaptive domain (``SolverSettings(grid="graded",
  adaptive_domain=True)``) at the reference node counts, Richardson-extrapolated from the
  last three (observed order ``p`` from the three, limit ``f_3 + (f_3 - f_2)/(2^p - 1)``);
  central film, minimum film and p_max;
* the solves under test, each at ``--nodes``: the uniform grid on the fixed domain
  [-4, 4] (the old default), the uniform grid on the adaptive domain, and the graded grid
  on the adaptive domain; errors in per cent of the reference, Newton iterations (all
  stages of the cold solve), wall time, or the failure.

All in one process, one BLAS thread; times are comparable only within a run. The results
are in docs/solver.md ("Accuracy per node"). ``--json``: one object, ``{"cases": [one per M],
"machine": header}``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

R, E_REDUCED, ETA, SPEED = 0.1102, 1.669e9, 0.1, 0.05
MOES_LOADS = (1.0, 10.0, 26.0, 100.0, 1000.0, 10000.0)
QUANTITIES = ("central_film_thickness_m", "min_film_thickness_m", "max_total_pressure_Pa")
CONFIGURATIONS = {
    "uniform [-4, 4]": dict(grid="uniform", adaptive_domain=False),
    "uniform adaptive": dict(grid="uniform", adaptive_domain=True),
    "graded adaptive": dict(grid="graded", adaptive_domain=True),
}


def load_for(moes_load: float, speed: float = SPEED) -> float:
    """``w`` [N/m] with Moes' ``M = W (2U)^(-1/2)`` at entrainment ``u_m = speed``."""
    two_u = ETA * 2.0 * speed / (E_REDUCED * R)
    return moes_load * math.sqrt(two_u) * E_REDUCED * R


#: Cavitation model of every solve (``--cavitation``; default: SolverSettings' default).
CAVITATION: dict = {}


def solve(moes_load: float, nodes: int, **settings) -> dict:
    from kneetribo.errors import ConvergenceError
    from kneetribo.solvers.ehl.contact import LineContact, SolverSettings
    from kneetribo.solvers.ehl.steady import solve_steady

    contact = LineContact(R, E_REDUCED, ETA)
    w = load_for(moes_load)
    start = time.perf_counter()
    try:
        sol = solve_steady(
            contact, w, SPEED, SolverSettings(nodes=nodes, **settings, **CAVITATION)
        )
    except ConvergenceError as exc:
        return {
            "converged": False,
            "message": str(exc)[:160],
            "wall_s": time.perf_counter() - start,
        }
    out = {q: float(getattr(sol.summary, q)) for q in QUANTITIES}
    out.update(
        converged=True,
        iterations=int(sol.newton.iterations),
        domain=[sol.settings.domain_start, sol.settings.domain_end],
        wall_s=time.perf_counter() - start,
    )
    return out


def richardson(values: list[float]) -> tuple[float, float]:
    """Observed order and extrapolated limit from three values on grids refined by 2."""
    f1, f2, f3 = values[-3:]
    ratio = (f2 - f1) / (f3 - f2) if f3 != f2 else math.inf
    order = math.log2(abs(ratio)) if math.isfinite(ratio) and ratio != 0 else math.nan
    if not math.isfinite(order) or order <= 0:
        return order, f3
    return order, f3 + (f3 - f2) / (2.0**order - 1.0)


def study(moes_load: float, nodes: list[int], reference_nodes: list[int]) -> dict:
    from kneetribo.physics.film_thickness import moes_parameters

    w = load_for(moes_load)
    m, l_moes = moes_parameters(w, SPEED, ETA, R, E_REDUCED)
    refs = [solve(moes_load, n, grid="graded", adaptive_domain=True) for n in reference_nodes]
    out: dict = {
        "M": m,
        "L": l_moes,
        "W": w / (E_REDUCED * R),
        "U": ETA * SPEED / (E_REDUCED * R),
        "w_N_per_m": w,
        "u_m_per_s": SPEED,
        "reference_nodes": reference_nodes,
        "reference": {},
        "runs": [],
    }
    if all(r["converged"] for r in refs):
        for q in QUANTITIES:
            order, limit = richardson([r[q] for r in refs])
            out["reference"][q] = {"order": order, "limit": limit, "values": [r[q] for r in refs]}
        out["reference"]["iterations"] = [r["iterations"] for r in refs]
        out["reference"]["wall_s"] = [r["wall_s"] for r in refs]
    for n in nodes:
        for name, cfg in CONFIGURATIONS.items():
            run = solve(moes_load, n, **cfg)
            run.update(configuration=name, nodes=n)
            if run["converged"] and out["reference"]:
                for q in QUANTITIES:
                    run[f"{q}_error_pct"] = 100.0 * (run[q] / out["reference"][q]["limit"] - 1.0)
            out["runs"].append(run)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moes", type=float, nargs="*", default=MOES_LOADS)
    parser.add_argument("--nodes", type=int, nargs="*", default=[201])
    parser.add_argument("--reference-nodes", type=int, nargs="*", default=[401, 801, 1601])
    harness.add_json_flag(parser)
    parser.add_argument("--cavitation", choices=("jfo", "penalty"), default=None)
    args = parser.parse_args(argv)
    if args.cavitation is not None:
        CAVITATION["cavitation"] = args.cavitation
    from kneetribo.physics import greenwood_tripp

    greenwood_tripp.f52(1.0)
    results = [study(m, args.nodes, args.reference_nodes) for m in args.moes]
    if args.json:
        harness.print_json({"cases": results})
        return 0
    harness.print_header()
    for res in results:
        ref = res["reference"]
        print(
            f"M = {res['M']:.4g} (W = {res['W']:.3e}, U = {res['U']:.3e}, "
            f"w = {res['w_N_per_m']:.4g} N/m)"
        )
        if ref:
            hc = ref["central_film_thickness_m"]
            print(
                f"  reference {res['reference_nodes']}: h_c = {hc['limit']:.5e} m "
                f"(order {hc['order']:.2f}), h_min = "
                f"{ref['min_film_thickness_m']['limit']:.5e} m "
                f"(order {ref['min_film_thickness_m']['order']:.2f}), p_max = "
                f"{ref['max_total_pressure_Pa']['limit'] / 1e6:.4f} MPa; "
                f"iterations {ref['iterations']}, wall {[round(t, 2) for t in ref['wall_s']]} s"
            )
        else:
            print("  reference: not converged")
        for run in res["runs"]:
            label = f"  {run['configuration']:17s} {run['nodes']:5d}"
            if not run["converged"]:
                print(f"{label}: FAIL ({run['wall_s']:.2f} s) {run['message'][:70]}")
            elif ref:
                print(
                    f"{label}: h_c {run['central_film_thickness_m_error_pct']:+7.2f} %, "
                    f"h_min {run['min_film_thickness_m_error_pct']:+7.2f} %, "
                    f"p_max {run['max_total_pressure_Pa_error_pct']:+6.2f} %, "
                    f"{run['iterations']:3d} it, {run['wall_s']:.3f} s"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
