"""A small bring-your-own-loads study for the study-layer tests (no OpenSim, seconds)."""

from __future__ import annotations

from pathlib import Path

from kneetribo.cycles import CompartmentInputs
from kneetribo.examples import gait_like_cycle
from kneetribo.io.cycle_files import write_loads_csv

IMPLANT = """
[implant]
condyle_spacing_m = 0.044
[implant.medial]
femur_radius_m = 0.038
tibia_radius_m = -0.058
contact_length_m = 0.0283
[implant.lateral]
femur_radius_m = 0.038
tibia_radius_m = -0.058
contact_length_m = 0.0273
"""

SOLVER = """
[solver]
nodes = 101
min_steps = 150
"""


def write_cycles(folder: Path, peaks_N: list[float]) -> list[str]:
    """One CSV per cycle; the lateral compartment carries 70 % of the medial load."""
    names = []
    for k, peak in enumerate(peaks_N, start=1):
        medial = gait_like_cycle(samples=101, cycle_duration_s=1.1, peak_load_N=peak)
        lateral = gait_like_cycle(samples=101, cycle_duration_s=1.1, peak_load_N=0.7 * peak)
        inputs = CompartmentInputs(medial, lateral, medial.load_N + lateral.load_N)
        write_loads_csv(inputs, folder / f"cycle{k}.csv")
        names.append(f"cycle{k}.csv")
    return names


def write_study(folder: Path, subjects: dict[str, tuple[float, list[str]]], extra="") -> Path:
    """``subjects``: name → (mass, CSV names)."""
    text = 'name = "byo"\n' + IMPLANT + SOLVER + extra
    for name, (mass, files) in subjects.items():
        listed = ", ".join(f'"{f}"' for f in files)
        text += (
            f'\n[[subjects]]\nname = "{name}"\nmass_kg = {mass}\n'
            f"[[subjects.trials]]\ncompartment_loads = [{listed}]\n"
        )
    path = folder / "study.toml"
    path.write_text(text)
    return path
