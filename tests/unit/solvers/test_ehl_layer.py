"""The bonded-layer elastic model (kneetribo.physics.layer_elasticity) inside the EHL solver."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.solvers.ehl.contact import LineContact, SolverSettings
from kneetribo.solvers.ehl.steady import solve_steady
from kneetribo.solvers.ehl.transient import TransientStepper, solve_transient

R, E_REDUCED, ETA = 0.1102, 1.669e9, 0.1
# the uniform grid of the benchmark in docs/layer_elasticity.md
GRID = SolverSettings(nodes=801, domain_start=-6.0, domain_end=4.0, grid="uniform")


def _layer(thickness, **extra):
    return LineContact(R, E_REDUCED, ETA, elasticity="layer", layer_thickness_m=thickness, **extra)


def test_steady_layer_reproduces_the_layer_benchmark():
    # docs/layer_elasticity.md (smooth, 80 kN/m, u_m = 0.05 m/s, 801 nodes on [-6, 4], kernel
    # substituted in-process): half-space p_max 13.86 MPa, h_c 0.890 um; 6 mm layer 15.71 MPa,
    # 0.780 um. Through LineContact(elasticity="layer") the same.
    half = solve_steady(LineContact(R, E_REDUCED, ETA), 80e3, 0.05, GRID)
    layer = solve_steady(_layer(6e-3), 80e3, 0.05, GRID)
    assert float(half.summary.max_total_pressure_Pa) == pytest.approx(13.86e6, rel=5e-3)
    assert float(half.summary.central_film_thickness_m) == pytest.approx(0.890e-6, rel=5e-3)
    assert float(layer.summary.max_total_pressure_Pa) == pytest.approx(15.71e6, rel=5e-3)
    assert float(layer.summary.central_film_thickness_m) == pytest.approx(0.780e-6, rel=5e-3)


def test_a_thick_layer_is_the_half_space():
    # t = 0.5 m = 140 a: the layer matrix differs from the half-space one by a constant (the
    # datum, absorbed by h0) + O(a/t): films and pressures agree to ~1e-3
    settings = SolverSettings(nodes=201)
    half = solve_steady(LineContact(R, E_REDUCED, ETA), 80e3, 0.05, settings)
    thick = solve_steady(_layer(0.5), 80e3, 0.05, settings)
    np.testing.assert_allclose(
        thick.profiles.total_pressure_Pa, half.profiles.total_pressure_Pa, atol=2e-3 * 14e6
    )
    assert float(thick.summary.central_film_thickness_m) == pytest.approx(
        float(half.summary.central_film_thickness_m), rel=3e-3
    )


def test_layer_transient_and_checkpoint(tmp_path):
    # rough (calibrated asperities) 6 mm insert with the femur's compliance share; the smooth
    # version of this run stalls on 101 nodes with either elastic model (thin-film limit)
    from kneetribo.parameters import asperity_set

    contact = _layer(
        6e-3,
        roughness_rms_m=1.95e-6,
        asperity=asperity_set("calibrated-marian2023"),
        counterface_compliance_share=0.0032,
    )
    args = (contact, [0.0, 0.05], [60e3, 80e3], [0.05, 0.03])
    kw = {"settings": SolverSettings(nodes=101)}
    sol = solve_transient(*args, **kw)
    assert sol.completed
    stepper = TransientStepper(*args, **kw)
    stepper.run(max_steps=3)
    restarted = TransientStepper.restart(stepper.save(tmp_path / "c.npz"))
    assert restarted.contact == contact
    restarted.run()
    np.testing.assert_array_equal(restarted.solution().time_s, sol.time_s)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"elasticity": "layer"},
        {"elasticity": "plate"},
        {"elasticity": "layer", "layer_thickness_m": -1},
    ],
)
def test_bad_elastic_models_are_rejected(kwargs):
    with pytest.raises(ValueError):
        LineContact(R, E_REDUCED, ETA, **kwargs)
