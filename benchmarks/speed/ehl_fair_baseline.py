"""A fair speed baseline for the steady EHL solve: a vectorised dense Newton at equal accuracy.

Run ``python benchmarks/speed/ehl_fair_baseline.py [--moes 26 1000]
[--reference-nodes 401 801 1601] [--nodes 401 561 ...] [--json]`` (prints one JSON object, with
or without ``--json``, the machine header under ``"machine"``; about 10 min, most of it the
M = 1000 baseline at 4601 and 5321 nodes).

``benchmarks/speed/ehl.py`` times the package against the test oracle
:mod:`kneetribo.solvers.ehl.reference` (a finite-difference Jacobian built column by column in
Python loops), which is not a fair speed baseline. This script writes the straightforward
solver a competent user would write for the same problem, and times both at equal or better
accuracy of the central film:

* the same steady isoviscous smooth line contact, nondimensionalisation and discrete
  equations as ``ehl.reference`` / ``ehl`` on a uniform grid (Hertz scales of ``w``,
  ``u_ref = u_m``, ``W = pi/2``, ``U = 1``; finite-volume Reynolds with second-order upwind
  Couette flux and the Wu penalty on negative pressure rounded by ``PENALTY_ROUNDING``;
  piecewise-constant-pressure half-space influence matrix; trapezoid load balance);
* the film eliminated, ``H = H0 + X²/2 + K P``: unknowns are the interior pressures and
  ``H0`` (``N - 1``), the analytic dense Jacobian ``dR/dP + (dR/dH) K`` built with NumPy
  array operations (the banded ``dR/dH`` applied to shifted rows of ``K``; no loop over
  nodes), row-equilibrated dense LU (``numpy.linalg.solve``, LAPACK);
* damped Newton from the reference's Hertz start (Hertz pressure, Moes' central film), no
  step thinning the film by more than 75 %; pseudo-transient continuation (backward Euler in
  pseudo-time, as in ``ehl.reference``) only if that fails;
* the uniform grid spans the package's adaptive domain (``steady_domain`` of Moes' M, a
  domain fitted to the contact: the baseline is not handicapped by the old [-4, 4]) with
  ``X = 0`` a node; its node count is raised in ~``sqrt(2)`` steps (``--nodes``) until its
  central film error is no larger than that of the package's default solve.

The package solve is ``solve_steady(contact, w, u_m)`` with its defaults (graded grid of
201 nodes on the adaptive domain). Errors are against the Richardson extrapolation of
graded-grid solves at ``--reference-nodes`` (``benchmarks/maps/ehl_accuracy.py``'s ``solve`` and
``richardson``). Correctness check: the baseline's converged central film agrees with the
package's uniform-grid solve on the same grid (same nodes and domain) to < 0.1 %.

All in one process, one BLAS thread; the ratio baseline/package is meaningful, absolute
times are not. Results: docs/solver.md ("Fair baseline (benchmarks/speed/ehl_fair_baseline.py)").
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
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402

# benchmarks/maps/ehl_accuracy.py: the reference solves and the Richardson limit
sys.path.insert(0, str(harness.BENCHMARKS / "maps"))
import ehl_accuracy  # noqa: E402

R, E_REDUCED, ETA, SPEED = (
    ehl_accuracy.R,
    ehl_accuracy.E_REDUCED,
    ehl_accuracy.ETA,
    ehl_accuracy.SPEED,
)
PENALTY = 1e2  # SolverSettings.cavitation_penalty default
TOLERANCE = 1e-9  # SolverSettings.newton_tolerance default
MAX_THINNING = 0.75  # no Newton step thins the film by more than this fraction
#: uniform node counts of the baseline, ~sqrt(2) apart (5321: M = 1000 is -0.41 % at 4601)
BASELINE_NODES = [401, 561, 801, 1121, 1601, 2281, 3241, 4601, 5321, 6481]
CHECK_TOLERANCE = 1e-3  # baseline vs package on the same grid, relative central film


class DenseNewtonLineContact:
    """Steady smooth isoviscous line contact on a uniform grid, dense vectorised Newton."""

    def __init__(self, w: float, u_m: float, nodes: int, domain: tuple[float, float]):
        from kneetribo.physics.elasticity import line_contact_influence_matrix
        from kneetribo.physics.reynolds import PENALTY_ROUNDING

        self.rounding = PENALTY_ROUNDING
        a = math.sqrt(8.0 * w * R / (math.pi * E_REDUCED))
        p_h = math.sqrt(w * E_REDUCED / (2.0 * math.pi * R))
        self.a, self.p_h, self.film_scale = a, p_h, a * a / R
        self.eps = a**3 * p_h / (12.0 * ETA * R * R * u_m)
        self.u, self.load = 1.0, math.pi / 2.0
        self.w, self.u_m = w, u_m
        start, end = domain
        dx = (end - start) / (nodes - 1)
        left = int(round(-start / dx))
        self.x = (np.arange(nodes) - left) * dx  # X = 0 is node `left`
        self.n, self.dx, self.centre = nodes, dx, left
        self.k = line_contact_influence_matrix(nodes, dx)
        self.k_in = np.ascontiguousarray(self.k[:, 1:-1])  # P = 0 at both ends
        # K's rows with a zero row in front: row k of K is row k + 1 here (k = -1 is zero)
        self.k_padded = np.vstack([np.zeros((1, nodes - 2)), self.k_in])
        self.weights = np.full(nodes - 2, dx)  # trapezoid; the end nodes carry P = 0
        self.gap = 0.5 * self.x**2

    @property
    def domain(self) -> tuple[float, float]:
        return float(self.x[0]), float(self.x[-1])

    def film(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.zeros(self.n)
        p[1:-1] = z[:-1]
        return p, z[-1] + self.gap + self.k_in @ z[:-1]

    def residual_and_jacobian(self, z, rate=0.0, history=None, jacobian=True):
        """Reynolds rows (interior nodes), then the load row; the film rate is
        ``dH/dT = rate H + history`` (pseudo-transient continuation only)."""
        n, dx, eps, u = self.n, self.dx, self.eps, self.u
        p, h = self.film(z)
        h3 = 0.5 * (h[:-1] ** 3 + h[1:] ** 3)  # faces f = 0 .. n-2
        dp = (p[1:] - p[:-1]) / dx
        up = np.empty(n - 1)
        up[0] = h[0]
        up[1:] = 1.5 * h[1:-1] - 0.5 * h[:-2]
        flux = eps * h3 * dp - u * up
        q = z[:-1]
        wr = self.rounding
        neg = np.where(q < -wr, q + 0.5 * wr, np.where(q < 0.0, -0.5 * q * q / wr, 0.0))
        res = np.empty(n - 1)
        hi = h[1:-1]
        res[:-1] = flux[1:] - flux[:-1] - PENALTY * neg
        if rate:
            res[:-1] -= dx * (rate * hi + history)
        res[-1] = self.weights @ q - self.load
        if not jacobian:
            return res, None
        # d flux_f / d P_f, d P_{f+1} and d H_{f-1}, d H_f, d H_{f+1}
        c = eps * h3 / dx
        dflux_hf = 1.5 * eps * h[:-1] ** 2 * dp
        dflux_hf[0] -= u
        dflux_hf[1:] -= 1.5 * u
        dflux_hnext = 1.5 * eps * h[1:] ** 2 * dp
        dflux_hprev = np.zeros(n - 1)
        dflux_hprev[1:] = 0.5 * u
        # row i (interior node i = 1 .. n-2) = flux_i - flux_{i-1}: dR_i/dH_{i+s}, s = -2..1
        d_h = {
            -2: -dflux_hprev[:-1],
            -1: dflux_hprev[1:] - dflux_hf[:-1],
            0: dflux_hf[1:] - dflux_hnext[:-1],
            1: dflux_hnext[1:],
        }
        d_h[0] = d_h[0] - dx * rate
        d_h[-2] = d_h[-2].copy()
        d_h[-2][0] = 0.0  # row i = 1 has no H_{-1}
        jac = np.empty((n - 1, n - 1))
        jh = jac[:-1, :-1]
        # (dR/dH) K: four scaled, shifted row blocks of K (rows i + s, i = 1 .. n-2)
        kp = self.k_padded
        np.multiply(d_h[-2][:, None], kp[0 : n - 2], out=jh)
        for s in (-1, 0, 1):
            jh += d_h[s][:, None] * kp[2 + s : n + s]
        jac[:-1, -1] = d_h[-2] + d_h[-1] + d_h[0] + d_h[1]  # dH/dH0 = 1
        # direct pressure terms: tridiagonal Poiseuille part and the penalty
        dneg = np.where(q < -wr, 1.0, np.where(q < 0.0, -q / wr, 0.0))
        i = np.arange(n - 2)
        jac[i, i] += -c[1:] - c[:-1] - PENALTY * dneg
        jac[i[:-1], i[:-1] + 1] += c[1:-1]
        jac[i[1:], i[1:] - 1] += c[1:-1]
        jac[-1, :-1] = self.weights
        jac[-1, -1] = 0.0
        return res, jac

    def hertz_start(self) -> np.ndarray:
        """Hertz pressure of ``W`` (half-width 1) and ``H0`` giving Moes' central film."""
        from kneetribo.physics.film_thickness import moes_central_film_thickness_m

        p = np.sqrt(np.maximum(1.0 - self.x[1:-1] ** 2, 0.0))
        guess = moes_central_film_thickness_m(self.w, self.u_m, ETA, R, E_REDUCED)
        guess /= self.film_scale
        h0 = guess - float(self.k_in[self.centre] @ p)
        return np.concatenate([p, [h0]])

    def newton(self, z, max_iterations=40, tol=TOLERANCE, rate=0.0, history=None):
        """Damped Newton; returns ``(z, converged, iterations)``."""
        for it in range(1, max_iterations + 1):
            res, jac = self.residual_and_jacobian(z, rate, history)
            if not np.all(np.isfinite(res)):
                return z, False, it
            row = np.max(np.abs(jac), axis=1)
            try:
                dz = np.linalg.solve(jac / row[:, None], res / row)
            except np.linalg.LinAlgError:
                return z, False, it
            _, h = self.film(z)
            dh = -(self.k_in @ dz[:-1] + dz[-1])
            thinning = dh < 0.0
            damping = 1.0
            if np.any(thinning):
                damping = min(1.0, float(np.min(MAX_THINNING * h[thinning] / -dh[thinning])))
            z = z - damping * dz
            p, h = self.film(z)
            if not np.all(np.isfinite(z)) or np.min(h) <= 0.0:
                return z, False, it
            size = max(
                float(np.max(np.abs(dz[:-1]))) / max(float(np.max(np.abs(p))), 1e-12),
                abs(float(dz[-1])) / float(np.min(h)),
            )
            if damping == 1.0 and size < tol:
                return z, True, it
        return z, False, max_iterations

    def solve(self) -> tuple[np.ndarray, int, str]:
        """Damped Newton from the Hertz start; pseudo-transient continuation if it fails."""
        z0 = self.hertz_start()
        z, ok, total = self.newton(z0.copy(), max_iterations=30)
        if ok:
            return z, total, "newton"
        z, dtau = z0.copy(), 1e-2
        while dtau < 1e7:
            h_old = self.film(z)[1][1:-1]
            z_new, ok, its = self.newton(
                z.copy(), max_iterations=15, tol=1e-7, rate=1.0 / dtau, history=-h_old / dtau
            )
            total += its
            if not ok:
                dtau /= 16.0
                if dtau < 1e-8:
                    raise RuntimeError("baseline: pseudo-transient continuation stalled")
                continue
            z, dtau = z_new, dtau * 4.0
        z, ok, its = self.newton(z)
        if not ok:
            raise RuntimeError("baseline: Newton did not converge")
        return z, total + its, "pseudo-transient + newton"

    def central_film_m(self, z: np.ndarray) -> float:
        return float(self.film(z)[1][self.centre]) * self.film_scale


def package_solve(w: float, settings=None, repeats: int = 1):
    from kneetribo.solvers.ehl.contact import LineContact
    from kneetribo.solvers.ehl.steady import solve_steady

    contact = LineContact(R, E_REDUCED, ETA)
    timing = harness.best_of(repeats, lambda: solve_steady(contact, w, SPEED, settings))
    return timing.result, timing.best_s


def study(moes_load: float, reference_nodes: list[int], sweep: list[int]) -> dict:
    from kneetribo.physics.film_thickness import moes_parameters
    from kneetribo.solvers.ehl.contact import SolverSettings
    from kneetribo.solvers.ehl.grid import steady_domain

    w = ehl_accuracy.load_for(moes_load)
    m, _ = moes_parameters(w, SPEED, ETA, R, E_REDUCED)
    refs = [
        ehl_accuracy.solve(moes_load, n, grid="graded", adaptive_domain=True)
        for n in reference_nodes
    ]
    order, h_ref = ehl_accuracy.richardson([r["central_film_thickness_m"] for r in refs])

    sol, pkg_wall = package_solve(w, repeats=5)
    pkg_hc = float(sol.summary.central_film_thickness_m)
    pkg_err = 100.0 * (pkg_hc / h_ref - 1.0)
    out: dict = {
        "M": m,
        "w_N_per_m": w,
        "reference": {
            "nodes": reference_nodes,
            "order": order,
            "central_film_m": h_ref,
        },
        "package": {
            "settings": "solve_steady defaults (graded, adaptive domain)",
            "nodes": int(sol.settings.nodes),
            "domain": [sol.settings.domain_start, sol.settings.domain_end],
            "central_film_m": pkg_hc,
            "central_film_error_pct": pkg_err,
            "iterations": int(sol.newton.iterations),
            "wall_s": pkg_wall,
        },
        "baseline_sweep": [],
    }

    domain = steady_domain(m)
    chosen = None
    for nodes in sweep:
        base = DenseNewtonLineContact(w, SPEED, nodes, domain)
        start = time.perf_counter()
        try:
            z, its, path = base.solve()
        except RuntimeError as exc:
            out["baseline_sweep"].append(
                {
                    "nodes": nodes,
                    "converged": False,
                    "message": str(exc),
                    "wall_s": time.perf_counter() - start,
                }
            )
            continue
        wall = time.perf_counter() - start
        hc = base.central_film_m(z)
        run = {
            "nodes": nodes,
            "domain": list(base.domain),
            "converged": True,
            "path": path,
            "central_film_m": hc,
            "central_film_error_pct": 100.0 * (hc / h_ref - 1.0),
            "iterations": its,
            "wall_s": wall,
            "wall_per_iteration_s": wall / its,
        }
        out["baseline_sweep"].append(run)
        if abs(run["central_film_error_pct"]) <= abs(pkg_err):
            chosen = (base, z, run)
            break

    if chosen is None:
        out["baseline"] = None
        return out
    base, z, run = chosen
    out["baseline"] = run
    out["ratio_wall_baseline_over_package"] = run["wall_s"] / pkg_wall
    # correctness: the package's uniform-grid solve on exactly the baseline's grid
    settings = SolverSettings(
        nodes=base.n, domain_start=base.domain[0], domain_end=base.domain[1], grid="uniform"
    )
    same, same_wall = package_solve(w, settings)
    same_hc = float(same.summary.central_film_thickness_m)
    difference = abs(run["central_film_m"] / same_hc - 1.0)
    out["check_same_grid"] = {
        "nodes": base.n,
        "package_uniform_central_film_m": same_hc,
        "package_uniform_iterations": int(same.newton.iterations),
        "package_uniform_wall_s": same_wall,
        "relative_difference": difference,
        "passed": bool(difference < CHECK_TOLERANCE),
    }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moes", type=float, nargs="*", default=[26.0, 1000.0])
    parser.add_argument("--reference-nodes", type=int, nargs="*", default=[401, 801, 1601])
    parser.add_argument(
        "--nodes",
        type=int,
        nargs="*",
        default=BASELINE_NODES,
        help="uniform node counts tried in turn until the package's accuracy is reached",
    )
    harness.add_json_flag(parser, help="the same JSON object as the default output")
    args = parser.parse_args(argv)
    from kneetribo.physics import greenwood_tripp

    greenwood_tripp.f52(1.0)
    results = [study(m, args.reference_nodes, args.nodes) for m in args.moes]
    harness.print_json({"cases": results}, indent=1)
    ok = all(r.get("check_same_grid", {}).get("passed", False) for r in results)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
