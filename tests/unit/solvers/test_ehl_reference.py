"""The fast solver against the dense reference implementation on the same grid (test oracle).

Both solve the same discrete equations (``ehl.reference`` documents them and was written
without the fast solver's internals): the reference with the fluid pressure and the film as
separate unknowns, explicit loops, a finite-difference Jacobian and the closed-form
Greenwood–Tripp function instead of the table. Differences are then only Newton tolerances and
the table's interpolation error (< 4e-9 relative, test_greenwood_tripp.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetribo.parameters import asperity_set
from kneetribo.solvers.ehl.contact import LineContact, SolverSettings, TimeSettings
from kneetribo.solvers.ehl.reference import reference_steady, reference_transient
from kneetribo.solvers.ehl.steady import solve_steady
from kneetribo.solvers.ehl.transient import solve_transient


def _differences(p_fast, pa_fast, h_fast, p_ref, pa_ref, h_ref):
    """Max relative differences of total pressure and fluid pressure (to the peak) and film."""
    peak = np.max(p_ref + pa_ref)
    return (
        float(np.max(np.abs((p_fast + pa_fast) - (p_ref + pa_ref))) / peak),
        float(np.max(np.abs(p_fast - p_ref)) / peak),
        float(np.max(np.abs(h_fast / h_ref - 1.0))),
    )


def _contact(kind, knee):
    rough = (knee.roughness_rms_m, asperity_set("calibrated-marian2023"))
    base = (knee.radius_m, knee.reduced_modulus_Pa, knee.viscosity_Pa_s)
    return {
        "smooth": LineContact(*base),
        "rough": LineContact(*base, *rough),
        "dry": LineContact(*base, *rough, lubricated=False),
        "rigid": LineContact(*base, elastic=False),
    }[kind]


# (kind, load [N/m], u_m [m/s], nodes, domain): each converges directly from the Hertz start
STEADY_CASES = [
    ("smooth", 2200 / 0.0283, 0.2, 101, (-4.0, 4.0)),
    ("rough", 2200 / 0.0283, 0.05, 81, (-4.0, 4.0)),
    ("dry", 2200 / 0.0283, 0.05, 61, (-4.0, 4.0)),
    ("rigid", 1e4, 0.0566, 101, (-4.0, 1.5)),  # Martin-like: H0 ≈ 0.02 in Hertz units
]


@pytest.mark.parametrize(("kind", "w", "u", "nodes", "domain"), STEADY_CASES)
def test_steady_agrees_with_reference(knee, kind, w, u, nodes, domain):
    # Measured: differences 1e-14 (smooth), 1e-12 (rough, dry: the F_{5/2} table), film
    # 5e-12. Tolerance 1e-8: 10x the fast solver's Newton tolerance (1e-9 on the relative
    # correction), well above the table error.
    contact = _contact(kind, knee)
    settings = SolverSettings(  # the reference's model: penalty cavitation, uniform grid
        nodes=nodes,
        domain_start=domain[0],
        domain_end=domain[1],
        grid="uniform",
        cavitation="penalty",
    )
    fast = solve_steady(contact, w, u, settings)
    ref = reference_steady(contact, w, u, nodes, domain=domain)
    np.testing.assert_allclose(fast.profiles.x_m, ref.x_m, rtol=1e-13, atol=1e-18)
    prof = fast.profiles
    d_total, d_fluid, d_film = _differences(
        prof.fluid_pressure_Pa,
        prof.asperity_pressure_Pa,
        prof.film_thickness_m,
        ref.p_Pa,
        ref.p_a_Pa,
        ref.h_m,
    )
    assert d_total < 1e-8 and d_fluid < 1e-8 and d_film < 1e-8, (d_total, d_fluid, d_film)
    assert float(fast.summary.central_film_thickness_m) == pytest.approx(ref.h_c_m, rel=1e-8)
    if kind == "dry":
        assert np.max(np.abs(ref.p_Pa)) == 0.0  # the asperities carry the whole load


def test_short_rough_transient_agrees_with_reference(rough_contact, knee):
    # Four fixed BDF2 steps (BDF1 first) of a 5 % load ramp with decelerating entrainment.
    # Measured max film difference over the steps 4.4e-7, total pressure 7e-8 (Newton
    # tolerance 1e-9 per step; the reference converges to 1e-11). Before the chord-Newton fix
    # of 1f35c81 (theta >= 1 counted as converged) it was 2.2e-3. Tolerance 2e-6.
    w = knee.load_per_length_N_per_m
    time, load, speed = [0.0, 0.01], [w, 1.05 * w], [0.03, 0.02]
    ts = TimeSettings(adaptive=False, min_steps=4, newton_tolerance=1e-9, max_chord_iterations=30)
    fast = solve_transient(
        rough_contact,
        time,
        load,
        speed,
        settings=SolverSettings(nodes=61, grid="uniform", cavitation="penalty"),
        time_settings=ts,
    )
    ref = reference_transient(rough_contact, time, load, speed, steps=4, nodes=61)
    np.testing.assert_allclose(fast.time_s, ref.time_s, rtol=1e-12)
    prof = fast.profiles
    for k in range(len(ref.time_s)):
        d_total, _, d_film = _differences(
            prof.fluid_pressure_Pa[k],
            prof.asperity_pressure_Pa[k],
            prof.film_thickness_m[k],
            ref.p_Pa[k],
            ref.p_a_Pa[k],
            ref.h_m[k],
        )
        assert d_total < 2e-6 and d_film < 2e-6, (k, d_total, d_film)


def test_rigid_squeeze_transient_agrees_with_reference(knee):
    # Pure squeeze from rest (zero pressure at h0 = 20 um) under constant load, 8 fixed steps
    # down to ~10 um. Measured max film difference 1.0e-9, pressure 7.5e-10. Before 1f35c81
    # (predictor extrapolated from the zero-pressure start) the fast solver's film was 1e4-1e5
    # times too thick from step 3 on. Tolerance 1e-7.
    contact = LineContact(
        knee.radius_m, knee.reduced_modulus_Pa, knee.viscosity_Pa_s, elastic=False
    )
    w, h00 = knee.load_per_length_N_per_m, 20e-6
    k = w / (3 * math.pi * knee.viscosity_Pa_s * knee.radius_m * math.sqrt(2 * knee.radius_m))
    span = 2 * (1 / math.sqrt(10e-6) - 1 / math.sqrt(h00)) / k
    args = ([0.0, span], [w, w], [0.0, 0.0])
    ts = TimeSettings(adaptive=False, min_steps=8, newton_tolerance=1e-9, max_chord_iterations=30)
    fast = solve_transient(
        contact,
        *args,
        settings=SolverSettings(nodes=61, grid="uniform"),
        time_settings=ts,
        initial_separation_m=h00,
    )
    ref = reference_transient(contact, *args, steps=8, nodes=61, initial_separation_m=h00)
    film = np.max(np.abs(fast.profiles.film_thickness_m / ref.h_m - 1.0))
    pressure = np.max(np.abs(fast.profiles.fluid_pressure_Pa - ref.p_Pa)) / np.max(ref.p_Pa)
    assert film < 1e-7 and pressure < 1e-7, (film, pressure)
