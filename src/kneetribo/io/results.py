"""Results as xarray Datasets written to NetCDF (units in attributes), written atomically."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from kneetribo import __version__
from kneetribo.io.atomic import atomic_write

_PROFILE_VARIABLES = {
    "fluid_pressure": ("fluid_pressure_Pa", "Pa", "hydrodynamic (fluid) pressure p"),
    "asperity_pressure": ("asperity_pressure_Pa", "Pa", "Greenwood-Tripp asperity pressure p_a"),
    "film_thickness": ("film_thickness_m", "m", "film thickness h"),
    "deformation": ("deformation_m", "m", "elastic deformation delta (log-kernel datum)"),
}
_SUMMARY_VARIABLES = {
    "max_total_pressure": ("max_total_pressure_Pa", "Pa", "maximum of p + p_a"),
    "max_fluid_pressure": ("max_fluid_pressure_Pa", "Pa", "maximum of p"),
    "central_film_thickness": ("central_film_m", "m", "film thickness at x = 0"),
    "min_film_thickness": ("min_film_m", "m", "smallest film in the loaded zone"),
    "lambda_central": ("lambda_central", "1", "film parameter h_c / sigma"),
    "lambda_min": ("lambda_min", "1", "film parameter h_min / sigma"),
    "asperity_load_fraction": ("asperity_load_fraction", "1", "asperity share of the load"),
    "asperity_load_per_length": (
        "asperity_load_per_length_N_per_m",
        "N m-1",
        "integral of p_a over x",
    ),
    "load_balance_residual": ("load_balance_residual", "1", "|int(p+p_a)dx - w| / w"),
    "inlet_mass_flow": ("inlet_mass_flow_kg_per_m_s", "kg m-1 s-1", "mass flow in +x, first face"),
    "outlet_mass_flow": ("outlet_mass_flow_kg_per_m_s", "kg m-1 s-1", "mass flow in +x, last face"),
}


def tribo_result_dataset(result):
    """xarray Dataset of a :class:`kneetribo.stages.tribo.TriboContactResult`.

    Dimensions ``time`` (accepted steps) and ``x`` (grid). Units are in each variable's
    ``units`` attribute; settings, parameters and the friction metrics in the global ones.
    """
    import xarray as xr

    sol = result.solution
    coords = {
        "time": ("time", sol.time_s, {"units": "s", "long_name": "time"}),
        "x": ("x", sol.profiles.x_m, {"units": "m", "long_name": "rolling direction"}),
    }
    data = {}
    for name, (field, units, long_name) in _PROFILE_VARIABLES.items():
        data[name] = (("time", "x"), getattr(sol.profiles, field), _attrs(units, long_name))
    data["separation"] = (
        "time",
        sol.profiles.separation_m,
        _attrs("m", "rigid-body separation h0"),
    )
    for name, (field, units, long_name) in _SUMMARY_VARIABLES.items():
        data[name] = ("time", getattr(sol.summary, field), _attrs(units, long_name))
    length = result.contact_length_m
    data["load"] = ("time", sol.load_per_length_N_per_m * length, _attrs("N", "contact force F"))
    data["entrainment_velocity"] = (
        "time",
        sol.entrainment_velocity_m_per_s,
        _attrs("m s-1", "u_m = (u_fem + u_tib)/2"),
    )
    data["sliding_velocity"] = (
        "time",
        sol.sliding_velocity_m_per_s,
        _attrs("m s-1", "du = u_fem - u_tib"),
    )
    data["newton_iterations"] = ("time", sol.newton_iterations, _attrs("1", "Newton iterations"))
    stage = result.stage
    attrs = {
        "title": "kneetribo transient mixed-EHL line contact",
        "kneetribo_version": __version__,
        "completed": int(sol.completed),
        "message": sol.message,
        "contact_length_m": length,
        "equivalent_radius_m": sol.contact.radius_m,
        "reduced_modulus_Pa": sol.contact.reduced_modulus_Pa,
        "viscosity_Pa_s": sol.contact.viscosity_Pa_s,
        "roughness_rms_m": sol.contact.roughness_rms_m,
        "asperity_set": stage.asperity_set_name if sol.contact.rough else "none",
        "asperity_source": sol.contact.asperity.source if sol.contact.rough else "",
        "solid_friction_coefficient": stage.solid_friction_coefficient,
        "solid_friction_impulse_N_s": result.solid_friction_impulse_N_s,
        "solid_friction_energy_J": result.solid_friction_energy_J,
        "rejected_steps": sol.rejected_steps,
        "reference_half_width_m": sol.scales.half_width_m,
        "reference_pressure_Pa": sol.scales.pressure_Pa,
    }
    for prefix, settings in (("solver_", sol.settings), ("time_", sol.time_settings)):
        for key, value in dataclasses.asdict(settings).items():
            attrs[prefix + key] = "none" if value is None else value
    attrs = {k: (int(v) if isinstance(v, bool) else v) for k, v in attrs.items()}
    return xr.Dataset(data_vars=data, coords=coords, attrs=attrs)


def _attrs(units: str, long_name: str) -> dict[str, str]:
    return {"units": units, "long_name": long_name}


def write_netcdf_atomic(dataset, path: str | Path) -> Path:
    """Write ``dataset`` to NetCDF at ``path`` atomically (see :mod:`kneetribo.io.atomic`)."""
    return atomic_write(path, lambda tmp: dataset.to_netcdf(tmp, engine="netcdf4"))


def finite_or_none(value) -> float | None:
    """JSON-friendly float: NaN/inf become ``None``."""
    value = float(value)
    return value if np.isfinite(value) else None
