"""Cycle-wide calibration of the Greenwood–Tripp asperity parameters, and named-set files.

The asperity pressure of Greenwood & Tripp (1970) is ``p_a = K E* F_{5/2}(λ)`` with
``K = (16√2/15) π (nβσ)² √(σ/β)``: for a given ``σ/β`` the one free number is ``nβσ``. The
paper (Rothammer et al. 2023) does not give its asperity parameters, only the outcome — the
film parameter stays between ≈ 1 and just above 2 over the gait cycle at maximum pressures of
2–14 MPa. :func:`calibrate_asperities` therefore fits ``nβσ`` so that a stated target over a
whole transient gait cycle is met: by default, that the smallest ``λ_min`` over the cycle
equals 1 (the lower end of the paper's range). Each trial value is one transient mixed-EHL
run; the film parameter rises monotonically with the asperity stiffness, so a bracketing
root finder (Brent) on ``log(nβσ)`` converges in a handful of runs.

The result is stored as a named set in a JSON file (:func:`write_asperity_set`), with the
target and the cycle it was fitted on in its ``source``; a study uses it through
``roughness.asperity_set_file`` and ``roughness.asperity_set``.

References
----------
Greenwood J. A., Tripp J. H. (1970). The contact of two nominally flat rough surfaces.
*Proc. Inst. Mech. Eng.* 185, 625–633.
Rothammer B. et al. (2023), *Biomech. Model. Mechanobiol.* (the reference paper).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from kneetribo.errors import InputError
from kneetribo.io.atomic import atomic_write_text
from kneetribo.physics.greenwood_tripp import AsperityParameters

FORMAT = "kneetribo-asperity-sets"


@dataclass(frozen=True)
class CalibrationTarget:
    """What the calibration matches over one compartment's gait cycle.

    Attributes
    ----------
    min_film_parameter : float
        The smallest ``λ_min = h_min/σ`` over the cycle [-] (paper: ≈ 1).
    roughness_over_radius : float
        ``σ/β`` kept fixed [-] (Greenwood & Williamson 1966: 1e-4 … 1e-2).
    """

    min_film_parameter: float = 1.0
    roughness_over_radius: float = 1e-3

    def label(self) -> str:
        return (
            f"min lambda_min = {self.min_film_parameter:g} over the gait cycle "
            f"(sigma/beta = {self.roughness_over_radius:g})"
        )


@dataclass(frozen=True)
class CalibrationResult:
    """A fitted set and how it performs on the cycle it was fitted on.

    Attributes
    ----------
    parameters : AsperityParameters
    evaluations : list of (float, float)
        ``(nβσ, min λ_min)`` of every run the root finder made.
    min_film_parameter, max_film_parameter : float
        Range of ``λ_min`` over the cycle with the fitted set [-].
    max_total_pressure_range_Pa : (float, float)
        Range over the cycle of the maximum total pressure [Pa].
    """

    parameters: AsperityParameters
    evaluations: list
    min_film_parameter: float
    max_film_parameter: float
    max_total_pressure_range_Pa: tuple[float, float]


def calibrate_asperities(
    chain,
    inputs,
    compartment: str = "medial",
    target: CalibrationTarget = CalibrationTarget(),
    *,
    name: str = "calibrated",
    bracket: tuple[float, float] = (0.3, 10.0),
    rtol: float = 1e-3,
    progress: Callable[[str], None] | None = None,
) -> CalibrationResult:
    """Fit ``nβσ`` so that the cycle's smallest ``λ_min`` equals the target.

    Parameters
    ----------
    chain : kneetribo.chain.KneeTriboChain
        Implant, materials, lubricant, roughness and solver settings (its asperity set is
        replaced by each trial set).
    inputs : kneetribo.cycles.CompartmentInputs
        The gait cycle to fit on.
    compartment : {"medial", "lateral"}
    target : CalibrationTarget
    name : str
        Name of the fitted set.
    bracket : (float, float)
        Search interval of ``nβσ`` [-].
    rtol : float
        Relative tolerance on ``nβσ``.

    Raises
    ------
    InputError
        If the target is not reached anywhere in the bracket (with the values at its ends).
    """
    if not chain.tribo.roughness_rms_m > 0:
        raise InputError("asperity calibration needs rough surfaces (roughness rms_m > 0)")
    evaluations: list[tuple[float, float]] = []
    results = {}

    def run(nbs: float):
        if nbs in results:  # brentq evaluates the bracket ends again
            return float(np.min(results[nbs].solution.summary.film_parameter_min))
        trial = AsperityParameters(
            name=name,
            density_radius_roughness=nbs,
            roughness_over_radius=target.roughness_over_radius,
            source="trial",
        )
        trial_chain = replace(chain, tribo=replace(chain.tribo, asperity_parameters=trial))
        result = trial_chain.run_compartment(inputs, compartment)
        if not result.solution.completed:
            raise InputError(
                f"calibration run with n*beta*sigma = {nbs:g} stopped early: "
                f"{result.solution.message}"
            )
        lam = float(np.min(result.solution.summary.film_parameter_min))
        evaluations.append((nbs, lam))
        results[nbs] = result
        if progress is not None:
            progress(f"n*beta*sigma = {nbs:.5g}: min lambda_min = {lam:.4f}")
        return lam

    def residual(log_nbs: float) -> float:
        return math.log(run(math.exp(log_nbs)) / target.min_film_parameter)

    lo, hi = (math.log(b) for b in bracket)
    f_lo, f_hi = residual(lo), residual(hi)
    if f_lo * f_hi > 0:
        raise InputError(
            f"the target {target.label()} is outside the bracket n*beta*sigma = "
            f"{bracket[0]:g} … {bracket[1]:g} (min lambda_min {evaluations[0][1]:.3g} … "
            f"{evaluations[1][1]:.3g})"
        )
    root = math.exp(brentq(residual, lo, hi, rtol=rtol, xtol=rtol * 1e-3))
    best = min(results, key=lambda v: abs(v - root))
    if abs(best - root) > rtol * root:
        run(root)
        best = root
    result = results[best]
    summary = result.solution.summary
    label = f"calibrated to {target.label()}"
    source = f"{label}; fitted on {inputs.source or 'the given cycle'} ({compartment})"
    parameters = AsperityParameters(
        name=name,
        density_radius_roughness=best,
        roughness_over_radius=target.roughness_over_radius,
        source=source,
    )
    return CalibrationResult(
        parameters=parameters,
        evaluations=evaluations,
        min_film_parameter=float(np.min(summary.film_parameter_min)),
        max_film_parameter=float(np.max(summary.film_parameter_min)),
        max_total_pressure_range_Pa=(
            float(np.min(summary.max_total_pressure_Pa)),
            float(np.max(summary.max_total_pressure_Pa)),
        ),
    )


# ------------------------------------------------------------------------------------------
# files of named sets


def read_asperity_sets(path: str | Path) -> dict[str, AsperityParameters]:
    """Read a named-set file written by :func:`write_asperity_set`."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read the asperity-set file ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(f"{path}: not a kneetribo asperity-set file (format != {FORMAT!r})")
    sets = {}
    for k, entry in enumerate(data.get("sets", [])):
        try:
            sets[entry["name"]] = AsperityParameters(
                name=str(entry["name"]),
                density_radius_roughness=float(entry["density_radius_roughness"]),
                roughness_over_radius=float(entry["roughness_over_radius"]),
                source=str(entry.get("source", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: sets[{k}]: {exc}") from None
    return sets


def write_asperity_set(path: str | Path, parameters: AsperityParameters, **extra) -> Path:
    """Add (or replace) a named set in a set file, atomically; ``extra`` is stored with it."""
    path = Path(path)
    entries = []
    if path.is_file():
        read_asperity_sets(path)  # validates
        entries = json.loads(path.read_text(encoding="utf-8"))["sets"]
    entries = [e for e in entries if e["name"] != parameters.name]
    entries.append(
        {
            "name": parameters.name,
            "density_radius_roughness": parameters.density_radius_roughness,
            "roughness_over_radius": parameters.roughness_over_radius,
            "source": parameters.source,
            **extra,
        }
    )
    text = json.dumps({"format": FORMAT, "sets": entries}, indent=1)
    return atomic_write_text(path, text + "\n")
