"""Shared contacts and helpers of the EHL solver tests (the paper's knee pair, SPEC.md)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from kneetribo.parameters import asperity_set
from kneetribo.solvers.ehl.contact import LineContact, SolverSettings
from kneetribo.solvers.ehl.start import contact_guess
from kneetribo.solvers.ehl.steady import solve_steady

KNEE = SimpleNamespace(
    radius_m=0.1102,  # conforming equivalent radius (SPEC)
    reduced_modulus_Pa=1669e6,
    viscosity_Pa_s=0.1,
    load_per_length_N_per_m=2200.0 / 0.0283,  # S3 medial peak: 2.2 kN on 28.3 mm
    roughness_rms_m=1.95e-6,
)


#: Contact length of the built-in gait example [m] (its loads per unit length).
GAIT_LENGTH_M = 0.0283


@pytest.fixture(scope="module")
def gait_args():
    """The built-in gait example (101 samples) as ``TransientStepper``'s first arguments:
    the rough knee contact, times, loads per length and the two velocities."""
    from kneetribo.examples import gait_like_cycle

    cycle = gait_like_cycle(samples=101)
    return (
        LineContact(
            KNEE.radius_m,
            KNEE.reduced_modulus_Pa,
            KNEE.viscosity_Pa_s,
            KNEE.roughness_rms_m,
            asperity_set("calibrated-marian2023"),
        ),
        cycle.time_s,
        cycle.load_N / GAIT_LENGTH_M,
        cycle.entrainment_velocity_m_per_s,
        cycle.sliding_velocity_m_per_s,
    )


@pytest.fixture(scope="session")
def knee():
    return KNEE


@pytest.fixture(scope="session")
def smooth_contact():
    return LineContact(KNEE.radius_m, KNEE.reduced_modulus_Pa, KNEE.viscosity_Pa_s)


@pytest.fixture(scope="session")
def rough_contact():
    return LineContact(
        KNEE.radius_m,
        KNEE.reduced_modulus_Pa,
        KNEE.viscosity_Pa_s,
        KNEE.roughness_rms_m,
        asperity_set("calibrated-marian2023"),
    )


def _entrainment_for_moes_load(m: float, w: float = KNEE.load_per_length_N_per_m) -> float:
    """``u_m`` that gives Moes' load parameter ``M = W (2U)^-1/2`` for the knee contact."""
    w_dimless = w / (KNEE.reduced_modulus_Pa * KNEE.radius_m)
    return (
        (w_dimless / m) ** 2 * KNEE.reduced_modulus_Pa * KNEE.radius_m / (2 * KNEE.viscosity_Pa_s)
    )


def _solve_on_grids(contact, w, u, grids, domain=(-4.0, 4.0)):
    """Steady solutions on successively finer grids, each started from the previous one.

    The coarse solution's total pressure (and film content, with JFO) is interpolated to the
    next grid and its separation kept (the kernel datum does not depend on the grid): a
    continuation in N only, the converged discrete solution does not depend on the start.
    Uniform grids (what the tests' measured orders and dX are for; the default core grid
    made the linear interpolation start from the wrong nodes: 37-46 iterations at 1601 and
    3201 nodes, M = 1000, instead of 6-9).
    """
    out, guess = [], None
    for n in grids:
        settings = SolverSettings(
            nodes=n, domain_start=domain[0], domain_end=domain[1], grid="uniform"
        )
        start = None
        if guess is not None:
            x = np.linspace(domain[0], domain[1], n)
            x_coarse, z_coarse = guess  # (Q, H0), or (Q, theta, H0) with JFO
            m = x_coarse.size
            parts = [np.interp(x, x_coarse, z_coarse[k * m : (k + 1) * m]) for k in
                     range((z_coarse.size - 1) // m)]  # fmt: skip
            start = np.concatenate([*parts, z_coarse[-1:]])
        sol = solve_steady(contact, w, u, settings, initial_unknowns=start)
        out.append(sol)
        guess = (np.linspace(domain[0], domain[1], n), sol.unknowns)
    return out


def _richardson(values, ratio=2.0):
    """Observed order and extrapolated limit from three values on grids refined by ``ratio``."""
    a, b, c = values
    order = math.log((a - b) / (b - c)) / math.log(ratio)
    return order, c + (c - b) / (ratio**order - 1.0)


def _hertz_measures(x_over_a, pressure_over_ph):
    """Maximum pressure and the half-width ``2 sqrt(second central moment)`` of a profile.

    For the Hertz ellipse both are 1 (moment of sqrt(1 - X²): 1/4); the moment half-width is
    insensitive to the grid and to the EHL inlet/outlet details, unlike a zero crossing.
    """
    x, p = np.asarray(x_over_a), np.asarray(pressure_over_ph)
    load = np.trapezoid(p, x)
    mean = np.trapezoid(p * x, x) / load
    variance = np.trapezoid(p * (x - mean) ** 2, x) / load
    return float(p.max()), float(2.0 * math.sqrt(variance))


@pytest.fixture(scope="session")
def moes_speed():
    return _entrainment_for_moes_load


@pytest.fixture(scope="session")
def solve_on_grids():
    return _solve_on_grids


@pytest.fixture(scope="session")
def richardson():
    return _richardson


@pytest.fixture(scope="session")
def hertz_measures():
    return _hertz_measures


@pytest.fixture
def check_jacobian():
    """``check_jacobian(disc, direction, seed)``: the analytic Jacobian of a discretisation
    against central finite differences at a random state (negative pressures, and a random
    film content with JFO), to 1e-8 of its largest entry."""
    import math

    from kneetribo.solvers.ehl.contact import Conditions

    def check(disc, direction, seed):
        rng = np.random.default_rng(seed)
        n = disc.n
        z = contact_guess(disc, math.pi / 2, 1.0)
        z[:n] += 0.05 * rng.standard_normal(n)  # negative pressures too
        if disc.jfo:
            z[n : 2 * n] = 1.0 - 0.5 * rng.random(n)
        cond = Conditions(direction, math.pi / 2, 3.0, 0.1 * rng.random(n))
        _, fields = disc.residual(z, cond)
        jac = disc.jacobian(fields, cond)
        fd = np.zeros_like(jac)
        for j in range(z.size):
            d = 1e-7 * max(1.0, abs(z[j]))
            zp, zm = z.copy(), z.copy()
            zp[j] += d
            zm[j] -= d
            fd[:, j] = (disc.residual(zp, cond)[0] - disc.residual(zm, cond)[0]) / (2 * d)
        assert np.max(np.abs(jac - fd)) < 1e-8 * np.max(np.abs(jac))

    return check
