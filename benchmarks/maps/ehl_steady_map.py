"""Convergence map of the cold steady EHL solve: Moes' M × entrainment speed.

Run ``python benchmarks/maps/ehl_steady_map.py [--rough] [--nodes N] [--uniform [--fixed-domain]]
[--json]``. By default each point is one cold
:func:`kneetribo.solvers.ehl.steady.solve_steady` with its default settings
(``STEADY_DEFAULT_SETTINGS``: graded grid, adaptive domain, 201 nodes; ``--nodes`` changes
the node count only). ``--uniform`` uses
``SolverSettings(nodes=N, adaptive_domain=True, grid="uniform")`` (the uniform grid, round 2's
CLI), ``--fixed-domain`` the uniform grid on [-4, 4]. For each
``M`` and ``u_m`` the load is ``w = M sqrt(2U) E'R`` with ``2U = eta (u_1 + u_2)/(E'R)``
(the sum velocity, Moes 1992), on the knee pair (R = 0.1102 m, E' = 1.669 GPa,
eta = 0.1 Pa s); ``--rough`` adds the knee roughness (sigma = 1.95 µm, asperity set
``calibrated-marian2023``, as ``tests/unit/solvers/conftest.py``). The table gives the
Newton iterations (all stages; ``+c`` the coarse-grid iterations of grid sequencing), the
central film over Moes' formula (and h_c/sigma when rough) and the wall time per point.
In Hertz units the smooth isoviscous problem depends on M alone, so a smooth row should
repeat the same numbers along u (it checks the scaling).

``--nodes-sweep [N ...]`` (default 201 801 1601 3201) instead times the cold solve of the
smooth M = 26 case (35.3 kN/m, 0.05 m/s) at each node count with grid sequencing (the
default) and without it, and prints their agreement, and ``--split`` the time per
residual, Jacobian and LU at the largest N. The results are in docs/solver.md.
``--json``: one object, ``{"rows": [one per point, or per node count and the split],
"machine": header}``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

R, E_REDUCED, ETA, SIGMA = 0.1102, 1.669e9, 0.1, 1.95e-6
MOES_LOADS = (1.0, 10.0, 100.0, 1000.0, 10000.0)
SPEEDS = (5e-4, 5e-3, 5e-2, 0.5, 1.0)
SWEEP_LOAD, SWEEP_SPEED = 35.3e3, 0.05


def load_for(moes_load: float, speed: float) -> float:
    """``w`` [N/m] with Moes' ``M = W (2U)^(-1/2)`` at entrainment ``u_m = speed``."""
    two_u = ETA * 2.0 * speed / (E_REDUCED * R)
    return moes_load * math.sqrt(two_u) * E_REDUCED * R


def contact_for(rough: bool):
    from kneetribo.parameters import asperity_set
    from kneetribo.solvers.ehl.contact import LineContact

    if rough:
        return LineContact(R, E_REDUCED, ETA, SIGMA, asperity_set("calibrated-marian2023"))
    return LineContact(R, E_REDUCED, ETA)


def settings_for(nodes: int | None, uniform: bool, fixed_domain: bool):
    from kneetribo.solvers.ehl.contact import STEADY_DEFAULT_SETTINGS, SolverSettings

    if uniform or fixed_domain:
        return SolverSettings(
            nodes=nodes or 801, adaptive_domain=not fixed_domain, grid="uniform"
        )
    if nodes is None:
        return STEADY_DEFAULT_SETTINGS
    return replace(STEADY_DEFAULT_SETTINGS, nodes=nodes)


def point(moes_load: float, speed: float, contact, settings) -> dict:
    from kneetribo.errors import ConvergenceError
    from kneetribo.physics import film_thickness
    from kneetribo.solvers.ehl.steady import solve_steady

    w = load_for(moes_load, speed)
    start = time.perf_counter()
    out = {"M": moes_load, "u_m_per_s": speed, "w_N_per_m": w, "nodes": settings.nodes}
    try:
        sol = solve_steady(contact, w, speed, settings)
    except ConvergenceError as exc:
        out.update(converged=False, message=str(exc)[:200])
    else:
        h_c = float(sol.summary.central_film_thickness_m)
        out.update(
            converged=True,
            iterations=int(sol.newton.iterations),
            coarse_iterations=int(sol.newton.coarse_iterations),
            domain=[sol.settings.domain_start, sol.settings.domain_end],
            central_over_moes=h_c
            / film_thickness.moes_central_film_thickness_m(w, speed, ETA, R, E_REDUCED),
            central_over_martin=h_c / film_thickness.martin_film_thickness_m(w, speed, ETA, R),
            central_over_sigma=h_c / contact.roughness_rms_m if contact.rough else None,
        )
    out["wall_s"] = time.perf_counter() - start
    return out


def print_map(rows: list[dict], moes: list[float], speeds: list[float], rough: bool) -> None:
    print("| M | " + " | ".join(f"u = {u:g} m/s" for u in speeds) + " |")
    print("|---" * (len(speeds) + 1) + "|")
    for m in moes:
        cells = []
        for r in (r for r in rows if r["M"] == m):
            if not r["converged"]:
                cells.append(f"fail ({r['wall_s']:.2f} s)")
                continue
            its = f"{r['iterations']}" + (
                f"+{r['coarse_iterations']}c" if r["coarse_iterations"] else ""
            )
            film = f"{r['central_over_moes']:.3f}"
            if rough:
                film += f", λ {r['central_over_sigma']:.2f}"
            cells.append(f"{its} it, {film}, {r['wall_s'] * 1e3:.0f} ms")
        print(f"| {m:g} | " + " | ".join(cells) + " |")
    print("cells: Newton iterations, h_c/Moes" + (", h_c/sigma" if rough else "") + ", wall")


def nodes_sweep(nodes_list: list[int], split: bool) -> list[dict]:
    import numpy as np

    from kneetribo.solvers.ehl import steady
    from kneetribo.solvers.ehl.contact import STEADY_DEFAULT_SETTINGS
    from kneetribo.solvers.ehl.steady import solve_steady

    contact = contact_for(False)
    rows = []
    for n in nodes_list:
        settings = replace(STEADY_DEFAULT_SETTINGS, nodes=n)
        start = time.perf_counter()
        seq = solve_steady(contact, SWEEP_LOAD, SWEEP_SPEED, settings)
        t_seq = time.perf_counter() - start
        sequenced = steady.sequenced  # the plain cold solve: grid sequencing switched off
        steady.sequenced = lambda disc: False
        try:
            start = time.perf_counter()
            plain = solve_steady(contact, SWEEP_LOAD, SWEEP_SPEED, settings)
            t_plain = time.perf_counter() - start
        finally:
            steady.sequenced = sequenced
        q_seq, q_plain = seq.unknowns[:-1], plain.unknowns[:-1]
        rows.append(
            {
                "nodes": n,
                "iterations": int(seq.newton.iterations),
                "coarse_iterations": int(seq.newton.coarse_iterations),
                "wall_s": t_seq,
                "plain_iterations": int(plain.newton.iterations),
                "plain_wall_s": t_plain,
                "pressure_difference": float(
                    np.max(np.abs(q_seq - q_plain)) / np.max(np.abs(q_plain))
                ),
                "central_film_difference": abs(
                    float(seq.summary.central_film_thickness_m)
                    / float(plain.summary.central_film_thickness_m)
                    - 1.0
                ),
                "min_film_difference": abs(
                    float(seq.summary.min_film_thickness_m)
                    / float(plain.summary.min_film_thickness_m)
                    - 1.0
                ),
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    if split:
        rows.append(time_split(max(nodes_list)))
    return rows


def time_split(n: int) -> dict:
    """Best-of-3 time of one residual, Jacobian, LU and solve at the converged state."""
    import numpy as np

    from kneetribo.solvers.ehl.contact import STEADY_DEFAULT_SETTINGS, Conditions
    from kneetribo.solvers.ehl.discretisation import discretise
    from kneetribo.solvers.ehl.linalg import Factorisation
    from kneetribo.solvers.ehl.steady import solve_steady

    contact = contact_for(False)
    sol = solve_steady(
        contact, SWEEP_LOAD, SWEEP_SPEED, replace(STEADY_DEFAULT_SETTINGS, nodes=n)
    )
    disc = discretise(contact, sol.settings, SWEEP_LOAD, SWEEP_SPEED)
    cond = Conditions(entrainment=1.0, load=math.pi / 2)
    z = sol.unknowns

    def best(fn):
        timing = harness.best_of(3, fn)
        return timing.best_s, timing.result

    t_res, (r, fields) = best(lambda: disc.residual(z, cond))
    t_jac, jac = best(lambda: disc.jacobian(fields, cond))
    factors = Factorisation()
    t_lu, _ = best(lambda: factors.factorise(jac.copy()))
    t_solve, dz = best(lambda: factors.solve(r))
    t_film, _ = best(lambda: disc.kernel @ dz[: disc.n])
    return {
        "split_nodes": n,
        "residual_s": t_res,
        "jacobian_s": t_jac,
        "lu_s": t_lu,
        "solve_s": t_solve,
        "film_change_s": t_film,
        "jacobian_MB": jac.nbytes / 1e6,
        "max_abs_residual": float(np.max(np.abs(r))),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=None, help="default: the default grid")
    parser.add_argument("--rough", action="store_true", help="the knee roughness")
    parser.add_argument("--uniform", action="store_true", help="uniform grid, adaptive domain")
    parser.add_argument("--fixed-domain", action="store_true", help="uniform on [-4, 4]")
    parser.add_argument("--moes", type=float, nargs="*", default=MOES_LOADS)
    parser.add_argument("--speeds", type=float, nargs="*", default=SPEEDS)
    parser.add_argument("--nodes-sweep", type=int, nargs="*", default=None)
    parser.add_argument("--split", action="store_true", help="with --nodes-sweep: time split")
    parser.add_argument(
        "--cavitation", choices=("penalty", "jfo"), default=None, help="default: the default"
    )
    harness.add_json_flag(parser)
    args = parser.parse_args(argv)
    if args.nodes_sweep is not None:
        rows = nodes_sweep(args.nodes_sweep or [201, 801, 1601, 3201], args.split)
        if args.json:
            harness.print_json({"rows": rows})
            return 0
        harness.print_header()
        print(f"smooth, w = {SWEEP_LOAD:g} N/m, u = {SWEEP_SPEED:g} m/s (M = 26), graded")
        print(
            "| nodes | iterations (+coarse) | wall | plain cold: it, wall "
            "| max dQ/Q | dh_c | dh_min |"
        )
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            if "nodes" not in r:
                continue
            print(
                f"| {r['nodes']} | {r['iterations']} (+{r['coarse_iterations']}) | "
                f"{r['wall_s']:.2f} s | {r['plain_iterations']}, {r['plain_wall_s']:.2f} s | "
                f"{r['pressure_difference']:.1e} | {r['central_film_difference']:.1e} | "
                f"{r['min_film_difference']:.1e} |"
            )
        for r in rows:
            if "split_nodes" in r:
                ms = {k: 1e3 * v for k, v in r.items() if k.endswith("_s")}
                print(
                    f"time split at {r['split_nodes']} nodes: residual {ms['residual_s']:.1f} ms,"
                    f" Jacobian {ms['jacobian_s']:.1f} ms, LU {ms['lu_s']:.1f} ms,"
                    f" solve {ms['solve_s']:.1f} ms, film change {ms['film_change_s']:.1f} ms"
                )
        return 0
    contact = contact_for(args.rough)
    settings = settings_for(args.nodes, args.uniform, args.fixed_domain)
    if args.cavitation is not None:
        settings = replace(settings, cavitation=args.cavitation)
    rows = [point(m, u, contact, settings) for m in args.moes for u in args.speeds]
    if args.json:
        harness.print_json({"rows": rows})
        return 0
    harness.print_header()
    grid = "graded" if settings.grid == "graded" else "uniform"
    domain = "[-4, 4]" if args.fixed_domain else "adaptive"
    print(
        f"{'rough' if args.rough else 'smooth'}, {settings.nodes} nodes, {grid}, {domain},"
        f" {settings.cavitation} cavitation"
    )
    print_map(rows, args.moes, args.speeds, args.rough)
    total = sum(r["wall_s"] for r in rows)
    print(f"total wall time {total:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
