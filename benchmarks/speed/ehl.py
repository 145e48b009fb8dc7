"""Benchmark of the tribo-contact solver: one gait cycle of one compartment, and a steady solve.

Run ``python benchmarks/speed/ehl.py [--json] [--nodes N] [--min-steps K]``. Everything is timed in
this one process, so ratios (penalty against JFO cavitation, the steady solve against the
dense reference implementation :mod:`kneetribo.solvers.ehl.reference`) are meaningful even
on a loaded machine; absolute times are not. BLAS threads are pinned to one before NumPy
loads ("one core"), and the Greenwood–Tripp table is built and each cycle run once before
timing (best of ``--repeats``).

The gait cycle (built-in example, rough, 28.3 mm contact) runs at the package's default
settings — JFO cavitation, the core grid, the compiled kernels where numba is installed
(``kernels="auto"``), ``TimeSettings()`` (``min_steps`` 250, unless ``--min-steps``) —, again
with ``kernels="numpy"`` (``cycle_kernels_speedup``: the NumPy run's time over the default's)
and with ``cavitation="penalty"``. The steady solve compares like
with like: the reference's model (penalty cavitation, uniform grid on [-4, 4]).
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_json_flag(parser)
    parser.add_argument("--nodes", type=int, default=201, help="grid nodes (default 201)")
    parser.add_argument(
        "--min-steps", type=int, default=None, help="minimum time steps (default: TimeSettings)"
    )
    parser.add_argument("--repeats", type=int, default=3, help="timed cycle runs (best of)")
    parser.add_argument(
        "--reference-nodes", type=int, default=None, help="grid of the reference (default: same)"
    )
    args = parser.parse_args(argv)

    from kneetribo.examples import gait_like_cycle
    from kneetribo.physics import greenwood_tripp
    from kneetribo.solvers.ehl.contact import SolverSettings, TimeSettings
    from kneetribo.solvers.ehl.reference import reference_steady
    from kneetribo.solvers.ehl.steady import solve_steady
    from kneetribo.stages.tribo import TriboContactStage

    greenwood_tripp.f52(1.0)  # build the table outside the timings
    time_settings = (
        TimeSettings() if args.min_steps is None else TimeSettings(min_steps=args.min_steps)
    )
    cycle = gait_like_cycle()
    length = 0.0283
    cycles = {}
    # the default run (JFO, the kernels "auto" resolves to), the NumPy code of the same run
    # (the reference the compiled kernels are tested against), and the penalty model
    runs = {
        "jfo": SolverSettings(nodes=args.nodes),
        "jfo-numpy": SolverSettings(nodes=args.nodes, kernels="numpy"),
        "penalty": SolverSettings(nodes=args.nodes, cavitation="penalty"),
    }
    for name, solver in runs.items():
        stage = TriboContactStage(solver=solver, time=time_settings)
        stage.run(cycle, length)  # warm-up (caches, first-call costs)
        timing = harness.best_of(args.repeats, lambda stage=stage: stage.run(cycle, length))
        cycles[name] = (timing.best_s, timing.result)
    contact = stage.contact()
    cycle_wall, result = cycles["jfo"]
    sol = result.solution

    # steady: the load peak of the cycle at a typical stance entrainment speed
    w_peak, u_steady = float(cycle.load_N.max()) / length, 0.02
    repeats = 5
    start = time.perf_counter()
    for _ in range(repeats):
        # the reference solver's grid (uniform on [-4, 4]): the same discrete problem
        steady = solve_steady(
            contact,
            w_peak,
            u_steady,
            SolverSettings(nodes=args.nodes, grid="uniform", cavitation="penalty"),
        )
    steady_wall = (time.perf_counter() - start) / repeats

    ref_nodes = args.reference_nodes or args.nodes
    start = time.perf_counter()
    reference = reference_steady(contact, w_peak, u_steady, nodes=ref_nodes)
    reference_wall = time.perf_counter() - start
    agreement = abs(reference.h_c_m - float(steady.summary.central_film_thickness_m)) / float(
        steady.summary.central_film_thickness_m
    )

    floor = linear_algebra_floor(args.nodes, sol)

    out = {
        "nodes": args.nodes,
        "cavitation": sol.settings.cavitation,
        "min_steps": time_settings.min_steps,
        "kernels": sol.settings.kernels,
        "cycle_wall_s": cycle_wall,
        "cycle_numpy_kernels_wall_s": cycles["jfo-numpy"][0],
        "cycle_kernels_speedup": cycles["jfo-numpy"][0] / cycle_wall,
        "cycle_penalty_wall_s": cycles["penalty"][0],
        "cycle_jfo_over_penalty": cycle_wall / cycles["penalty"][0],
        "cycle_steps": int(sol.time_s.size - 1),
        "cycle_rejected_steps": int(sol.rejected_steps),
        "cycle_newton_iterations": int(sol.newton_iterations.sum()),
        "cycle_factorisations": int(sol.factorisations.sum()),
        "time_per_step_ms": 1e3 * cycle_wall / max(1, sol.time_s.size - 1),
        "cycle_linear_algebra_floor_s": floor,
        "cycle_wall_over_floor": cycle_wall / floor,
        "steady_wall_s": steady_wall,
        "steady_iterations": int(steady.newton.iterations),
        "reference_nodes": ref_nodes,
        "reference_steady_wall_s": reference_wall,
        "steady_speedup_vs_reference": reference_wall / steady_wall,
        "steady_relative_difference_vs_reference": agreement if ref_nodes == args.nodes else None,
        "cycle_max_total_pressure_MPa": float(sol.summary.max_total_pressure_Pa.max() / 1e6),
        "cycle_lambda_central_range": [
            float(sol.summary.film_parameter_central.min()),
            float(sol.summary.film_parameter_central.max()),
        ],
    }
    if args.json:
        harness.print_json(out)
    else:
        harness.print_header()
        for key, value in out.items():
            print(f"{key:40s} {value}")
    return 0


def linear_algebra_floor(nodes: int, sol) -> float:
    """The cycle's unavoidable dense linear algebra [s], timed here at the run's counts.

    Per factorisation: the LU (LAPACK getrf) of the ``(N+1)²`` Schur complement of the JFO
    Jacobian and the banded-Reynolds-times-kernel product that builds it (a 5-diagonal CSR
    matrix times the dense ``N²`` kernel); per Newton iteration: one solve with the factors
    (getrs, one right-hand side) and two kernel products (the film of the residual and the
    film change of the correction). Everything else the solver does per iteration
    (elementwise residual terms, the Schur elimination, the row updates, the step logic) is
    O(N) or O(N k) work that a compiled inner loop would make negligible: ``wall / floor`` is
    how far the NumPy implementation is from such a loop (docs/solver.md, "Cost per step").
    The row updates' solves (``k`` right-hand sides per factorisation for the ``k`` nodes
    whose complementarity rows changed) are not counted: the floor is a lower bound.
    """
    import numpy as np
    import scipy.sparse
    from scipy.linalg import lapack

    from kneetribo.physics.elasticity import nonuniform_influence_matrix
    from kneetribo.solvers.ehl.grid import CORE_GRID_HALF_WIDTH, core_grid

    rng = np.random.default_rng(0)
    x = core_grid(nodes, -4.0, 4.0, CORE_GRID_HALF_WIDTH)
    kernel = nonuniform_influence_matrix(x)
    schur = np.asfortranarray(
        rng.standard_normal((nodes + 1, nodes + 1)) + nodes * np.eye(nodes + 1)
    )
    bands = scipy.sparse.diags(
        [rng.standard_normal(nodes - abs(o)) for o in (-2, -1, 0, 1, 2)],
        (-2, -1, 0, 1, 2),
        format="csr",
    )
    lu, piv, _ = lapack.dgetrf(schur)
    vector = rng.standard_normal(nodes + 1)

    def best(fn, number):
        def batch():
            for _ in range(number):
                fn()

        return harness.best_of(5, batch).best_s / number

    factorise = best(lambda: lapack.dgetrf(schur), 50) + best(lambda: bands @ kernel, 50)
    solve = best(lambda: lapack.dgetrs(lu, piv, vector), 500)
    product = best(lambda: kernel @ vector[:nodes], 500)
    iterations = int(sol.newton_iterations.sum())
    factorisations = int(sol.factorisations.sum())
    return factorisations * factorise + iterations * (solve + 2.0 * product)


if __name__ == "__main__":
    sys.exit(main())
