"""Static optimisation (OpenSim AnalyzeTool + StaticOptimization), with a retry of the frames
the optimiser leaves unsolved."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from kneetribo.io.atomic import atomic_write_text
from kneetribo.io.sto import read_sto
from kneetribo.msk import opensim_tools as ot
from kneetribo.msk.cache import StepCache, StepResult
from kneetribo.msk.inverse_dynamics import DynamicsInputs
from kneetribo.msk.reserves import add_reserve_actuators, with_stronger_reserves
from kneetribo.msk.settings import MskSettings


@dataclass(frozen=True)
class SoResult:
    """The ``so`` cache step.

    Attributes
    ----------
    model : Path
        The model with the reserve actuators (``model_reserves.osim``).
    forces : Path
        Actuator forces [N, N·m] (``so_StaticOptimization_force.sto``).
    failed_times_s : list of float
        Frames left unsolved [s].
    retried_times_s : list of float
        Frames first left unsolved and solved by the retry [s].
    step : StepResult
    key : dict
        The cache key parts of the solution (for joint reaction).
    """

    model: Path
    forces: Path
    failed_times_s: list[float]
    retried_times_s: list[float]
    step: StepResult
    key: dict

    @property
    def activations(self) -> Path:
        """Muscle activations (``so_StaticOptimization_activation.sto``, next to the forces)."""
        return self.forces.with_name("so_StaticOptimization_activation.sto")


def run_static_optimization(
    cache: StepCache, inputs: DynamicsInputs, settings: MskSettings
) -> SoResult:
    """Reserves added, static optimisation over the window, unsolved frames retried."""
    motion_dt = float(np.median(np.diff(read_sto(inputs.motion).time_s)))
    key = {
        **inputs.key,
        "exponent": settings.activation_exponent,
        "tol": settings.so_tolerance,
        "iter": settings.so_max_iterations,
        "residual": settings.residual_optimal_force_n,
        "reserve": settings.reserve_optimal_force_nm,
        "driver": settings.driver_optimal_force_nm,
        "contralateral": settings.contralateral_reserve_nm,
        "retry": [
            settings.so_retry_tolerance,
            settings.so_retry_max_iterations,
            settings.so_retry_contralateral_reserve_nm,
        ],
    }
    work = partial(_solve, inputs=inputs, settings=settings, dt=motion_dt)
    step = cache.run("so", key, work)
    return SoResult(
        model=step.folder / "model_reserves.osim",
        forces=step.folder / "so_StaticOptimization_force.sto",
        failed_times_s=list(step.info.get("failed_times_s", [])),
        retried_times_s=list(step.info.get("retried_times_s", [])),
        step=step,
        key=key,
    )


def _solve(folder: Path, *, inputs: DynamicsInputs, settings: MskSettings, dt: float) -> dict:
    reserves = add_reserve_actuators(
        inputs.model,
        folder / "model_reserves.osim",
        residual_optimal_force=settings.residual_optimal_force_n,
        reserve_optimal_force=settings.reserve_optimal_force_nm,
        driver_optimal_force=settings.driver_optimal_force_nm,
    )
    if settings.contralateral_reserve_nm is not None:
        other = "l" if settings.suffix == "r" else "r"
        with_stronger_reserves(
            folder / "model_reserves.osim",
            folder / "model_reserves.osim",
            other,
            settings.contralateral_reserve_nm,
        )
    forces, activations, failed = static_optimization(
        folder,
        **inputs.tool_arguments(model=folder / "model_reserves.osim"),
        activation_exponent=settings.activation_exponent,
        tolerance=settings.so_tolerance,
        max_iterations=settings.so_max_iterations,
    )
    retried = retry_failed_frames(folder, failed, forces, activations, dt, settings, inputs)
    failed = sorted(set(failed) - set(retried))
    return {"failed_times_s": failed, "retried_times_s": retried, "reserves": reserves}


def retry_failed_frames(
    folder: Path,
    failed: list[float],
    forces: Path,
    activations: Path,
    dt: float,
    settings: MskSettings,
    inputs: DynamicsInputs,
) -> list[float]:
    """Solve the frames StaticOptimization left unsolved again and splice them in.

    Consecutive failed frames are grouped; each group is re-solved from five frames
    before it (a warm start from solved frames) with ``so_retry_tolerance`` and
    ``so_retry_max_iterations``. AnalyzeTool filters the whole coordinate file whatever the
    analysed window, so the kinematics of a re-solved frame are those of the first run.

    Frames still unsolved get a second attempt in which the *other* leg's reserves have
    ``so_retry_contralateral_reserve_nm``: the problem is separable (no muscle crosses
    both legs, none acts on the pelvis coordinates), so the chosen leg's muscle forces and
    knee reaction do not depend on the other leg's reserves, and the optimiser no longer
    fails where the other leg's muscles saturate (DM treadmill: the left hip extensors at
    the left heel strike, "model appears too weak").

    Returns
    -------
    list of float
        Times [s] now solved (their rows replaced in the force and activation files).
    """
    if not failed or settings.so_retry_tolerance is None:
        return []
    groups: list[list[float]] = []
    for t in sorted(failed):
        if groups and t - groups[-1][-1] <= 5.5 * dt:
            groups[-1].append(t)
        else:
            groups.append([t])
    models = [folder / "model_reserves.osim"]
    if settings.so_retry_contralateral_reserve_nm is not None:
        other = "l" if settings.suffix == "r" else "r"
        strong = folder / "model_reserves_strong_other_leg.osim"
        with_stronger_reserves(models[0], strong, other, settings.so_retry_contralateral_reserve_nm)
        models.append(strong)
    solved: list[float] = []
    for k, group in enumerate(groups, start=1):
        for attempt, model in enumerate(models, start=1):
            group = [t for t in group if t not in solved]
            if not group:
                break
            sub = folder / f"retry{k}_{attempt}"
            sub.mkdir(exist_ok=True)
            t0 = max(inputs.window[0], group[0] - 5 * dt)
            t1 = min(inputs.window[1], group[-1] + 0.5 * dt)
            f, a, still = static_optimization(
                sub,
                **inputs.tool_arguments(model=model, time_range=(t0, t1)),
                activation_exponent=settings.activation_exponent,
                tolerance=settings.so_retry_tolerance,
                max_iterations=settings.so_retry_max_iterations,
            )
            good = [t for t in group if not any(abs(t - u) < 1e-6 for u in still)]
            replaced = splice_rows(forces, f, good)
            splice_rows(activations, a, replaced)
            solved += replaced
    return solved


# OpenSim ends the sentence with a period ("... at time = 2.4999699999999523."): the number
# pattern must not swallow it.
_FAILED = re.compile(
    r"could not find a solution at time\s*=\s*([-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)",
    re.IGNORECASE,
)


def failed_times_in_log(text: str) -> list[float]:
    """Times [s] of the frames StaticOptimization reports as unsolved in its log text."""
    return [float(m.group(1)) for m in _FAILED.finditer(text)]


def _table_rows(path: Path) -> tuple[list[str], list[tuple[float, str]]]:
    lines = path.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    head = lines[: end + 2]  # header, "endheader" and the column labels
    rows = [(float(line.split()[0]), line) for line in lines[end + 2 :] if line.strip()]
    return head, rows


def splice_rows(target: Path, source: Path, times: list[float], tol: float = 1e-6) -> list[float]:
    """Replace the rows of ``target`` at ``times`` by the rows of ``source`` at those times.

    Both files are OpenSim tables with the same columns (two StaticOptimization runs of one
    model). Rows are matched by time within ``tol``; returns the times actually replaced.
    """
    head, rows = _table_rows(target)
    _, new_rows = _table_rows(source)
    replaced = []
    for t in times:
        match = [line for time, line in new_rows if abs(time - t) <= tol]
        index = [k for k, (time, _) in enumerate(rows) if abs(time - t) <= tol]
        if match and index:
            rows[index[0]] = (rows[index[0]][0], match[0])
            replaced.append(t)
    atomic_write_text(target, "\n".join(head + [line for _, line in rows]) + "\n")
    return replaced


def static_optimization(
    folder: Path,
    *,
    model: Path,
    motion: Path,
    external_loads: Path,
    time_range: tuple[float, float],
    lowpass_hz: float,
    activation_exponent: float,
    tolerance: float,
    max_iterations: int,
    use_muscle_physiology: bool = True,
) -> tuple[Path, Path, list[float]]:
    """Static optimisation (OpenSim AnalyzeTool + StaticOptimization).

    The cost is the sum over actuators of activation^``activation_exponent`` (exponent 5:
    the fifth-order polynomial recruitment of the reference paper; Crowninshield & Brand
    1981 used a power of 3, OpenSim's default is 2).

    Returns
    -------
    forces, activations : Path
        ``so_StaticOptimization_force.sto`` (actuator forces [N, N·m]) and the activations.
    failed_times : list of float
        Times [s] of the frames where the optimiser did not converge (read from the log).
    """
    analysis = ot.analysis_element("StaticOptimization", time_range)
    ET.SubElement(analysis, "use_model_force_set").text = "true"
    ET.SubElement(analysis, "activation_exponent").text = f"{activation_exponent:g}"
    ET.SubElement(analysis, "use_muscle_physiology").text = (
        "true" if use_muscle_physiology else "false"
    )
    ET.SubElement(analysis, "optimizer_convergence_criterion").text = f"{tolerance:g}"
    ET.SubElement(analysis, "optimizer_max_iterations").text = str(int(max_iterations))
    log = ot.run_analysis(
        folder,
        "so",
        analysis=analysis,
        model=model,
        motion=motion,
        external_loads=external_loads,
        time_range=time_range,
        lowpass_hz=lowpass_hz,
    )
    text = log.read_text(errors="replace") if log.is_file() else ""
    failed = failed_times_in_log(text)
    forces = ot.require_output(
        folder / "so_StaticOptimization_force.sto", "StaticOptimization", log
    )
    activations = folder / "so_StaticOptimization_activation.sto"
    return forces, activations, failed
