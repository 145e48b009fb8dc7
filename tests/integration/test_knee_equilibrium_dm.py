"""Secondary-coordinate equilibrium of DM's knee (ligaments + elastic-foundation contact).

Passive flexion under a 50 N compressive load along the tibia's long axis: the five
tibiofemoral secondary coordinates are solved at 0, 30, 60 and 90° (the first frame is the
passive settle from the model's default pose, the others warm-start from the previous one).

Expected magnitudes (not tuned to this model):

* the centre of pressure of each compartment moves posteriorly with flexion (femoral
  rollback). Fluoroscopic studies of total knees (Dennis et al. 2003a, b) report mean 0-90°
  posterior translations of the condylar contact of a few mm, up to about 15 mm in single
  knees (and a paradoxical anterior slide in some cruciate-retaining ones); normal knees
  reach about 20 mm laterally. The CoP must also stay on the insert (AP half-length about
  23 mm). Asserted: 2-20 mm posterior in each compartment (the sign is the physics, the
  range only excludes a numerical artefact or a dislocation).
* the total contact force exceeds the applied 50 N (taut ligaments add compression) but stays
  below 2 kN (a few body weights would mean the ligaments are stretched far beyond their
  toe region).

Dennis, D. A., Komistek, R. D., Mahfouz, M. R. (2003a). In vivo fluoroscopic analysis of
fixed-bearing total knee replacements. *Clin. Orthop. Relat. Res.* 410, 114-130.
Dennis, D. A., Komistek, R. D., Mahfouz, M. R., Haas, B. D., Stiehl, J. B. (2003b).
Multicenter determination of in vivo kinematics after total knee arthroplasty. *Clin.
Orthop. Relat. Res.* 416, 37-57.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from kneetribo.msk.knee.equilibrium import KneeEquilibrium, TibiaLoad, _transform
from kneetribo.msk.knee.generalized_forces import wrench_generalized_forces
from kneetribo.msk.knee.sweep import solve_sweep

pytestmark = pytest.mark.slow

LOAD_N = 50.0
ANGLES_DEG = (0.0, 30.0, 60.0, 90.0)


@pytest.fixture(scope="module")
def knee(shared_data, tmp_path_factory):
    pytest.importorskip("opensim", reason="OpenSim 4.6 (pip install opensim) not installed")
    if not (shared_data / "grand-challenge-dm" / "implant" / "tibial_insert_contact.stl").is_file():
        pytest.skip("grand-challenge-dm/implant meshes not found")
    return KneeEquilibrium.from_dm(shared_data, tmp_path_factory.mktemp("dm_equilibrium"))


@pytest.fixture(scope="module")
def sweep(knee):
    t0 = time.perf_counter()
    out = solve_sweep(knee, "knee_flex_r", np.radians(ANGLES_DEG),
                      load=TibiaLoad.compressive(LOAD_N))
    print(f"\nsweep {ANGLES_DEG}: {time.perf_counter() - t0:.1f} s")
    for v, r in zip(ANGLES_DEG, out.results, strict=True):
        print(f"{v:5.1f} deg  {r.report.summary()}  CoP AP med "
              f"{1e3 * r.cop_ap_m['medial']:.2f} lat {1e3 * r.cop_ap_m['lateral']:.2f} mm")
    return out


def test_frames_and_compartments(knee):
    """The insert frame: +x posterior (tibia anterior = -x), +z medial for this right knee."""
    assert knee.anterior_in_target[0] < -0.99
    knee.set_primary({})
    rt, _ = _transform(knee._target, knee.state)
    rb, _ = _transform(knee._osim.Frame.safeDownCast(
        knee.model.getComponent("/bodyset/tibia_r")), knee.state)
    medial_in_insert = rt.T @ (-rb[:, 2])  # OpenSim z points right: lateral on the right leg
    assert medial_in_insert[2] > 0.99
    assert not any("patella_r" in b.bodies for b in knee.definition.ligaments
                   if b.name in knee.ligament_names)


def test_passive_settle_converges(knee, sweep):
    """Frame 0 is the passive settle at full extension from the default pose."""
    settle = sweep.results[0]
    rep = settle.report
    assert rep.converged, rep.summary()
    assert rep.force_residual_N <= knee.settings.force_tolerance_N
    assert rep.moment_residual_Nm <= knee.settings.moment_tolerance_Nm
    assert rep.iterations <= knee.settings.max_iterations
    total = settle.contact_force_N["total"]
    assert LOAD_N < total < 2000.0
    assert settle.contact_force_N["medial"] > 0 and settle.contact_force_N["lateral"] > 0
    # the default pose penetrates by > 1 mm (9 kN); the settled one is a realistic contact
    assert settle.evaluation.max_depth_m < 5e-4


def test_sweep_converges(knee, sweep):
    for v, r in zip(ANGLES_DEG, sweep.results, strict=True):
        assert r.report.converged, f"{v} deg: {r.report.summary()}"
        assert r.report.force_residual_N <= knee.settings.force_tolerance_N
        assert r.report.moment_residual_Nm <= knee.settings.moment_tolerance_Nm
    # plausible secondary kinematics: a few degrees of IE and VV, not a dislocation
    assert np.all(np.abs(np.degrees(sweep.column("knee_rot_r"))) < 10.0)
    assert np.all(np.abs(np.degrees(sweep.column("knee_add_r"))) < 5.0)


def test_centre_of_pressure_moves_posteriorly(sweep):
    for comp in ("medial", "lateral"):
        cop = sweep.cop_ap_m(comp)
        assert np.all(np.isfinite(cop)), comp
        shift = cop[-1] - cop[0]
        print(f"{comp}: CoP AP 0->90 deg {1e3 * shift:.1f} mm")
        assert -0.020 < shift < -0.002, f"{comp}: {1e3 * shift:.1f} mm"
        assert np.all(np.abs(cop) < 0.023)
    # rollback is monotone from 30 deg on (the 0-30 deg step may first move anteriorly)
    for comp in ("medial", "lateral"):
        assert np.all(np.diff(sweep.cop_ap_m(comp)[1:]) < 0.0)


def test_residual_by_independent_evaluation(knee, sweep):
    """At the solved 60° pose: (1) contact generalized forces with the tibia-femur twists
    from OpenSim's body velocities (u = e_k) instead of the finite-differenced transforms;
    (2) ligament generalized forces with OpenSim's virtual-power moment arms
    (``getLengtheningSpeed`` for u = e_k) instead of the length differences; (3) the energy
    gradient ``-dU/dq`` (ligament strain energy + foundation energy ``sum K d² A / 2h``, central
    differences) plus the load's generalized forces, i.e. no virtual-work transformation at
    all. (3) differs from the solver's residual because the lumped foundation force acts
    along the insert normal at the face centre (OpenSim-JAM's rule), while the energy
    gradient acts along the normal of the femoral triangle hit; measured < 0.5 N here, so
    the energy residual must be below twice the tolerance."""
    i = ANGLES_DEG.index(60.0)
    res = sweep.results[i]
    load = TibiaLoad.compressive(LOAD_N)
    knee.set_primary(res.primary)
    q = res.evaluation.q
    ev = knee.evaluate(q, load=load)
    np.testing.assert_allclose(ev.residual, res.evaluation.residual, atol=1e-6)

    # (1), (2): OpenSim velocities
    knee._set_secondary(q)
    s = knee.state
    rt, pt = _transform(knee._target, s)
    tot = ev.contact["total"]
    tau_c = np.empty(len(q))
    tau_l = np.empty(len(q))
    for k, name in enumerate(knee.secondary):
        for c in knee._coords.values():
            c.setSpeedValue(s, 0.0)
        knee._coords[name].setSpeedValue(s, 1.0)
        knee.model.realizeVelocity(s)
        vt, vf = knee._target.getVelocityInGround(s), knee._casting.getVelocityInGround(s)
        rf, pf = _transform(knee._casting, s)
        wt, lt = vt.get(0).to_numpy(), vt.get(1).to_numpy()
        wf, lf = vf.get(0).to_numpy(), vf.get(1).to_numpy()
        dv = rt.T @ (lt - (lf + np.cross(wf, pt - pf)))
        dw = rt.T @ (wt - wf)
        tau_c[k] = wrench_generalized_forces(tot.force_N, tot.moment_Nm, np.r_[dv, dw])[0]
        speeds = np.array([p.getLengtheningSpeed(s) for p in knee._paths])
        tau_l[k] = -speeds @ ev.ligament_force_N
    for c in knee._coords.values():
        c.setSpeedValue(s, 0.0)
    np.testing.assert_allclose(tau_c, ev.contact_gf, rtol=1e-3, atol=1e-3)
    # the ellipsoid-wrapped pMC bundles differ by up to 1.5 % in dl/dq
    atol = 0.02 * np.abs(ev.ligament_gf).max() + 0.1
    np.testing.assert_allclose(tau_l, ev.ligament_gf, atol=atol)

    # (3): energy gradient
    grad = np.empty(len(q))
    for k in range(len(q)):
        h = 1e-5 if knee.rotational[k] else 1e-6
        dq = np.zeros(len(q))
        dq[k] = h
        grad[k] = (knee.potential_energy_J(q + dq) - knee.potential_energy_J(q - dq)) / (2 * h)
    r_energy = -grad + ev.load_gf
    rot = knee.rotational
    print(f"energy residual: |R_F| {np.linalg.norm(r_energy[~rot]):.3f} N, "
          f"|R_M| {np.linalg.norm(r_energy[rot]):.4f} N m")
    assert np.linalg.norm(r_energy[~rot]) < 2 * knee.settings.force_tolerance_N
    assert np.linalg.norm(r_energy[rot]) < 2 * knee.settings.moment_tolerance_Nm


def test_passive_flexion_moment_is_small(sweep):
    """Without muscles the passive structures need only a few N m to hold the knee flexed
    (the extensor mechanism is relaxed and most ligaments are near slack)."""
    moments = np.array([r.primary_gf["knee_flex_r"] for r in sweep.results])
    assert np.all(np.isfinite(moments))
    assert np.all(np.abs(moments) < 30.0)
