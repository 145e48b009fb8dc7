"""Sweeps of the knee equilibrium along one primary coordinate (e.g. a passive flexion).

Frame after frame, each warm-started from the previous solution (linear extrapolation of the
two previous ones), large increments reached through intermediate solves (continuation), a
non-converged frame retried once without extrapolation: :func:`solve_sweep` (the equilibrium
does not import this module: no cycle).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from kneetribo.msk.knee.equilibrium import EquilibriumResult, KneeEquilibrium, TibiaLoad


@dataclass(frozen=True)
class EquilibriumSweep:
    """A sweep of one primary coordinate (rows = frames)."""

    coordinate: str
    values: np.ndarray
    secondary_names: tuple[str, ...]
    secondary: np.ndarray
    results: tuple[EquilibriumResult, ...]
    compressive_load_N: float

    def column(self, name: str) -> np.ndarray:
        return self.secondary[:, self.secondary_names.index(name)]

    def cop_ap_m(self, compartment: str) -> np.ndarray:
        return np.array([r.cop_ap_m[compartment] for r in self.results])

    @property
    def converged(self) -> np.ndarray:
        return np.array([r.report.converged for r in self.results])

    @property
    def time_s(self) -> np.ndarray:
        return np.array([r.report.time_s for r in self.results])

    def table(self) -> list[dict]:
        """One row per frame: angle [deg], secondary kinematics, CoPs, residual, time."""
        rows = []
        for v, r in zip(self.values, self.results, strict=True):
            rows.append({
                self.coordinate: float(v),
                **r.coordinates,
                **{f"cop_ap_{k}_m": c for k, c in r.cop_ap_m.items()},
                **{f"force_{k}_N": c for k, c in r.contact_force_N.items()},
                "force_residual_N": r.report.force_residual_N,
                "moment_residual_Nm": r.report.moment_residual_Nm,
                **{f"gf_{k}": v for k, v in r.primary_gf.items()},
                "iterations": r.report.iterations,
                "time_s": r.report.time_s,
                "status": r.report.reason,
            })
        return rows


class _Path:
    """``(value, q)`` of every solve of a sweep (substeps too) and the start it predicts."""

    def __init__(self, extrapolate: bool):
        self.extrapolate = extrapolate
        self.points: list[tuple[float, np.ndarray]] = []

    def append(self, value: float, q: np.ndarray) -> None:
        self.points.append((value, q))

    @property
    def last_q(self) -> np.ndarray:
        return self.points[-1][1]

    def predict(self, v):
        """Start for the solve at ``v``: the last solution, linearly extrapolated from the
        last two when ``extrapolate``; ``None`` (the default pose) before the first."""
        if not self.points:
            return None
        if len(self.points) == 1 or not self.extrapolate:
            return self.points[-1][1]
        (v1, q1), (v2, q2) = self.points[-2], self.points[-1]
        return q2 + (v - v2) / (v2 - v1) * (q2 - q1)


def _continuation(solve: Callable, path: _Path, previous: float, v: float,
                  max_increment: float, secondary) -> list:
    """Unreported intermediate solves between ``previous`` and ``v`` (no step larger than
    ``max_increment``); their reports."""
    spent = []
    n_sub = int(np.ceil(abs(v - previous) / max_increment - 1e-9))
    for vs in np.linspace(previous, v, n_sub + 1)[1:-1]:
        sub = solve(vs, path.predict(vs))
        spent.append(sub.report)
        path.append(float(vs), np.array([sub.coordinates[c] for c in secondary]))
    return spent


def _retry(solve: Callable, path: _Path, v: float, res, spent: list):
    """A non-converged frame solved again from the previous solution (no extrapolation);
    the better of the two kept, the other's report added to ``spent``."""
    spent.append(res.report)
    retry = solve(v, path.last_q)
    if retry.report.converged or (retry.report.force_residual_N
                                  < res.report.force_residual_N):
        return retry
    spent[-1] = retry.report
    return res


def _with_spent(res, spent: list):
    """``res`` with the iterations, evaluations and time of the ``spent`` solves added."""
    if not spent:
        return res
    rep = res.report
    return replace(res, report=replace(
        rep, iterations=rep.iterations + sum(r.iterations for r in spent),
        n_evaluations=rep.n_evaluations + sum(r.n_evaluations for r in spent),
        time_s=rep.time_s + sum(r.time_s for r in spent)))


def solve_sweep(knee: KneeEquilibrium, coordinate: str, values, *,
                primary: Mapping[str, float] | None = None, load: TibiaLoad | None = None,
                external=None, extrapolate: bool = True,
                max_increment: float = float(np.radians(10.0))) -> EquilibriumSweep:
    """Solve frame after frame along one primary coordinate.

    The first frame settles from the default secondary pose; each later frame starts from
    the previous solution (linearly extrapolated from the two previous ones when
    ``extrapolate``). A frame farther than ``max_increment`` (rad or m) from the previous
    one is reached through unreported intermediate solves (continuation); its report
    then counts their iterations, evaluations and time too. A frame that does not converge
    is retried once from the previous solution without extrapolation.
    """
    values = np.asarray(values, dtype=float)
    results, qs = [], []

    def solve(v, start):
        return knee.solve({**(primary or {}), coordinate: float(v)}, initial=start,
                          load=load, external=external)

    path = _Path(extrapolate)
    for i, v in enumerate(values):
        spent = (_continuation(solve, path, values[i - 1], v, max_increment, knee.secondary)
                 if i > 0 else [])
        res = solve(v, path.predict(v))
        if not res.report.converged and i > 0:
            res = _retry(solve, path, v, res, spent)
        res = _with_spent(res, spent)
        results.append(res)
        qs.append(np.array([res.coordinates[c] for c in knee.secondary]))
        path.append(float(v), qs[-1])
    f = 0.0 if load is None else float(np.linalg.norm(load.force_N))
    return EquilibriumSweep(coordinate=coordinate, values=values,
                            secondary_names=knee.secondary, secondary=np.array(qs),
                            results=tuple(results), compressive_load_N=f)
