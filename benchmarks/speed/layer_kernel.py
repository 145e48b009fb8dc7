"""Bonded-layer kernel: build timings, the knee case (dry and lubricated), DM's insert thickness.

Run ``python benchmarks/speed/layer_kernel.py [--json] [--no-ehl]``. Prints

- the time to build the layer influence matrix (cold cache) at 201/801/3201 nodes on the
  solver's default domain [-4, 4] for t/a = 0.05, 2.5 and 1000;
- the dry contact of the knee (R = 110.2 mm, E' of CoCr on UHMWPE, w = 35.3 and 80 kN/m) on a
  6, 8 and 10 mm UHMWPE layer on a rigid tray: peak pressure and half-width relative to Hertz
  (equivalent-body layer, and layer + CoCr half-space superposed);
- the thickness of the Grand Challenge (DM) insert under each compartment's dish bottom,
  measured on ``tibial_insert.stl`` along the vertical through the dish bottom found by
  :func:`kneetribo.physics.implant_surfaces.measure_implant`, and along the AP line through it;
- unless ``--no-ehl``: a smooth steady EHL solve (``u_m`` = 0.05 m/s, η = 0.1 Pa s, 801 nodes
  on [-6, 4]) with the
  half-space and with the layer kernel substituted in this process only (the solver module is
  not changed; this is how it would select the kernel).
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

import numpy as np  # noqa: E402

from kneetribo.physics import dry_line_contact as dry  # noqa: E402
from kneetribo.physics import hertz, materials  # noqa: E402
from kneetribo.physics import layer_elasticity as le  # noqa: E402
from kneetribo.physics.elasticity import line_contact_influence_matrix  # noqa: E402

RADIUS_M = 0.038 * 0.058 / (0.058 - 0.038)  # conforming R_f R_t/(R_t - R_f) = 110.2 mm
COCR = (240e9, 0.29)
UHMWPE = (660e6, 0.46)
LOADS_N_PER_M = (35.3e3, 80e3)
THICKNESSES_M = (6e-3, 8e-3, 10e-3)


def build_timings() -> list[dict]:
    rows = []
    for nodes in (201, 801, 3201):
        dx = 8.0 / (nodes - 1)
        for tau in (0.05, 2.5, 1000.0):
            le._layer_coefficients_cached.cache_clear()
            t0 = time.perf_counter()
            le.bonded_layer_influence_matrix(nodes, dx, tau, 0.46)
            t1 = time.perf_counter()
            le.bonded_layer_influence_matrix(nodes, dx, tau, 0.46)
            t2 = time.perf_counter()
            t3 = time.perf_counter()
            line_contact_influence_matrix(nodes, dx)
            t4 = time.perf_counter()
            rows.append(
                {
                    "nodes": nodes,
                    "t_over_a": tau,
                    "build_s": t1 - t0,
                    "cached_s": t2 - t1,
                    "half_space_s": t4 - t3,
                }
            )
    return rows


def knee_dry_contact(nodes: int = 801, half_domain: float = 1.6) -> list[dict]:
    e_prime = materials.reduced_modulus(*COCR, *UHMWPE)
    body = materials.equivalent_body(*COCR, *UHMWPE)
    share = le.counterface_compliance_share(*COCR, *UHMWPE)
    x = np.linspace(-half_domain, half_domain, nodes)
    dx = float(x[1] - x[0])
    rows = []
    for w in LOADS_N_PER_M:
        hz = hertz.hertz_line_contact(w, RADIUS_M, e_prime)
        for t in THICKNESSES_M:
            tau = t / hz.half_width_m
            row = {
                "load_N_per_m": w,
                "thickness_mm": t * 1e3,
                "hertz_half_width_mm": hz.half_width_m * 1e3,
                "hertz_peak_MPa": hz.max_pressure_Pa / 1e6,
                "t_over_a": tau,
            }
            for label, matrix in (
                (
                    "equivalent_body_layer",
                    le.bonded_layer_influence_matrix(nodes, dx, tau, body.poisson_ratio),
                ),
                (
                    "uhmwpe_layer_plus_cocr_half_space",
                    le.bonded_layer_influence_matrix(
                        nodes, dx, tau, UHMWPE[1], half_space_share=share
                    ),
                ),
            ):
                p, _ = dry.dry_line_contact(matrix, x)
                row[label] = {
                    "peak_over_hertz": float(p.max()),
                    "half_width_over_hertz": dry.contact_half_width(x, p),
                    "peak_MPa": float(p.max()) * hz.max_pressure_Pa / 1e6,
                    "half_width_mm": dry.contact_half_width(x, p) * hz.half_width_m * 1e3,
                }
            rows.append(row)
    return rows


def _vertical_hits(vertices: np.ndarray, faces: np.ndarray, x: float, z: float) -> np.ndarray:
    """Heights ``y`` where the vertical line through (x, z) crosses the triangles (file frame)."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    det = (b[:, 2] - c[:, 2]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 2] - c[:, 2])
    ok = np.abs(det) > 1e-30
    safe = np.where(ok, det, 1.0)
    l1 = ((b[:, 2] - c[:, 2]) * (x - c[:, 0]) + (c[:, 0] - b[:, 0]) * (z - c[:, 2])) / safe
    l2 = ((c[:, 2] - a[:, 2]) * (x - c[:, 0]) + (a[:, 0] - c[:, 0]) * (z - c[:, 2])) / safe
    l3 = 1.0 - l1 - l2
    inside = ok & (l1 >= 0) & (l2 >= 0) & (l3 >= 0)
    y = l1 * a[:, 1] + l2 * b[:, 1] + l3 * c[:, 1]
    return np.unique(np.round(y[inside], 9))


def insert_thickness(data_dir: Path) -> dict:
    from kneetribo.io.stl import read_stl
    from kneetribo.physics.implant_surfaces import measure_implant

    implant = data_dir / "grand-challenge-dm" / "implant"
    femur = read_stl(implant / "femoral_component_contact.stl")
    dish = read_stl(implant / "tibial_insert_contact.stl")
    insert = read_stl(implant / "tibial_insert.stl")
    tray = read_stl(implant / "tibial_tray.stl")
    m = measure_implant(femur.vertices, femur.faces, dish.vertices, dish.faces, side="right")
    to_knee = np.array(m.to_knee_frame)
    scale = 1.0 if m.length_unit == "m" else 1e-3
    out = {"length_unit": m.length_unit}
    for name in ("medial", "lateral"):
        comp = getattr(m, name)
        lowest = to_knee.T @ np.array(comp.tibia_lowest_point_m) / scale  # file frame
        hits = _vertical_hits(insert.vertices, insert.faces, lowest[0], lowest[2])
        tray_hits = _vertical_hits(tray.vertices, tray.faces, lowest[0], lowest[2])
        profile = []
        for ap_mm in (-10.0, -5.0, 0.0, 5.0, 10.0):
            # knee-frame anterior offset -> file x (anterior = -x in the DM files)
            offset = to_knee.T @ np.array([ap_mm * 1e-3, 0.0, 0.0]) / scale
            h = _vertical_hits(
                insert.vertices, insert.faces, lowest[0] + offset[0], lowest[2] + offset[2]
            )
            profile.append((ap_mm, float((h.max() - h.min()) * scale * 1e3)))
        out[name] = {
            "dish_bottom_knee_frame_m": [round(v, 5) for v in comp.tibia_lowest_point_m],
            "insert_surfaces_crossed_y": [float(v) for v in hits],
            "thickness_mm": float((hits.max() - hits.min()) * scale * 1e3),
            "tray_top_y": float(tray_hits.max()) if tray_hits.size else None,
            "thickness_along_ap_mm": profile,
        }
    return out


def knee_ehl(entrainment_m_per_s: float = 0.05) -> list[dict]:
    from kneetribo.solvers.ehl import discretisation
    from kneetribo.solvers.ehl.contact import LineContact, SolverSettings
    from kneetribo.solvers.ehl.steady import solve_steady

    e_prime = materials.reduced_modulus(*COCR, *UHMWPE)
    body = materials.equivalent_body(*COCR, *UHMWPE)
    contact = LineContact(
        radius_m=RADIUS_M, reduced_modulus_Pa=e_prime, viscosity_Pa_s=0.1
    )
    # 801 nodes on [-6, 4]: the film is within ~2 % of 1601 nodes (201 nodes on the default
    # [-4, 4] underestimates h_c of the half-space by ~30 % at 80 kN/m)
    # uniform: the substituted kernel below is the uniform-grid one
    settings = SolverSettings(
        nodes=801, domain_start=-6.0, domain_end=4.0, grid="uniform"
    )
    original = discretisation.line_contact_influence_matrix
    rows = []
    try:
        for w in LOADS_N_PER_M:
            hz = hertz.hertz_line_contact(w, RADIUS_M, e_prime)
            for t in (None, *THICKNESSES_M):
                if t is None:
                    discretisation.line_contact_influence_matrix = original
                else:
                    tau = t / hz.half_width_m
                    discretisation.line_contact_influence_matrix = lambda n, dx, tau=tau: (
                        le.bonded_layer_influence_matrix(n, dx, tau, body.poisson_ratio)
                    )
                sol = solve_steady(contact, w, entrainment_m_per_s, settings)
                s = sol.summary
                rows.append(
                    {
                        "load_N_per_m": w,
                        "thickness_mm": None if t is None else t * 1e3,
                        "max_pressure_MPa": float(s.max_total_pressure_Pa) / 1e6,
                        "central_film_um": float(s.central_film_thickness_m) * 1e6,
                        "min_film_um": float(s.min_film_thickness_m) * 1e6,
                    }
                )
    finally:
        discretisation.line_contact_influence_matrix = original
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_json_flag(parser)
    parser.add_argument("--no-ehl", action="store_true", help="skip the steady EHL solves")
    args = parser.parse_args(argv)
    data_dir = Path(os.environ.get("KNEETRIBO_DATA", "data"))
    result = {
        "timings": build_timings(),
        "knee_dry_contact": knee_dry_contact(),
        "dm_insert_thickness": insert_thickness(data_dir)
        if (data_dir / "grand-challenge-dm").is_dir()
        else None,
    }
    if not args.no_ehl:
        result["knee_ehl"] = knee_ehl()
    if args.json:
        harness.print_json(result, indent=1)
        return 0
    harness.print_header()
    print("build time of the layer matrix [s] (cold cache / cached / half-space)")
    for r in result["timings"]:
        print(
            f"  N={r['nodes']:5d} t/a={r['t_over_a']:7.2f}: {r['build_s']:.3f} / "
            f"{r['cached_s']:.3f} / {r['half_space_s']:.3f}"
        )
    print("knee dry contact on a bonded UHMWPE layer (peak and half-width / Hertz)")
    for r in result["knee_dry_contact"]:
        a, b = r["equivalent_body_layer"], r["uhmwpe_layer_plus_cocr_half_space"]
        print(
            f"  w={r['load_N_per_m'] / 1e3:5.1f} kN/m t={r['thickness_mm']:4.1f} mm "
            f"t/a={r['t_over_a']:.2f}: p0 {a['peak_MPa']:.2f} MPa ({a['peak_over_hertz']:.4f}; "
            f"+CoCr {b['peak_over_hertz']:.4f}), b {a['half_width_mm']:.3f} mm "
            f"({a['half_width_over_hertz']:.4f}); Hertz {r['hertz_peak_MPa']:.2f} MPa, "
            f"{r['hertz_half_width_mm']:.3f} mm"
        )
    if result["dm_insert_thickness"]:
        for name in ("medial", "lateral"):
            r = result["dm_insert_thickness"][name]
            print(
                f"DM insert {name}: {r['thickness_mm']:.3f} mm under the dish bottom "
                f"{r['dish_bottom_knee_frame_m']}, along AP (mm, mm): "
                f"{[(a, round(t, 3)) for a, t in r['thickness_along_ap_mm']]}"
            )
    for r in result.get("knee_ehl", []):
        print(
            f"  EHL w={r['load_N_per_m'] / 1e3:5.1f} kN/m t={r['thickness_mm']} mm: "
            f"p_max {r['max_pressure_MPa']:.2f} MPa, h_c {r['central_film_um']:.3f} um, "
            f"h_min {r['min_film_um']:.3f} um"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
