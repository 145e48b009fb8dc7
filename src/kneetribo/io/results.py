"""Results as xarray Datasets written to NetCDF (units in attributes), written atomically."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from kneetribo import __version__
from kneetribo.io.atomic import atomic_write
from kneetribo.variables import attrs as variable_attrs

#: Fields of :class:`~kneetribo.solvers.ehl.results.ContactProfiles` on (time, x), by the
#: names of the variable registry (:mod:`kneetribo.variables`).
PROFILE_VARIABLES = (
    "fluid_pressure_Pa",
    "asperity_pressure_Pa",
    "film_thickness_m",
    "deformation_m",
)
#: Fields of :class:`~kneetribo.solvers.ehl.results.ContactSummary` written per time step.
SUMMARY_VARIABLES = (
    "max_total_pressure_Pa",
    "max_fluid_pressure_Pa",
    "central_film_thickness_m",
    "min_film_thickness_m",
    "film_parameter_central",
    "film_parameter_min",
    "asperity_load_share",
    "asperity_load_per_length_N_per_m",
    "load_balance_residual",
    "inlet_mass_flow_kg_per_m_s",
    "outlet_mass_flow_kg_per_m_s",
)


def tribo_result_dataset(result):
    """xarray Dataset of a :class:`kneetribo.stages.tribo.TriboContactResult`.

    Dimensions ``time`` (accepted steps) and ``x`` (grid). Variables are named as in the
    registry (:mod:`kneetribo.variables`), with its ``units``, ``long_name`` and
    ``description`` attributes; settings, parameters and the friction metrics in the global ones.
    """
    import xarray as xr

    sol = result.solution
    coords = {
        "time": ("time", sol.time_s, {"units": "s", "long_name": "time"}),
        "x": ("x", sol.profiles.x_m, variable_attrs("x_m")),
    }
    data = {}
    for name in PROFILE_VARIABLES:
        data[name] = (("time", "x"), getattr(sol.profiles, name), variable_attrs(name))
    data["separation_m"] = ("time", sol.profiles.separation_m, variable_attrs("separation_m"))
    if getattr(sol, "film_content", None) is not None:  # JFO cavitation
        data["film_content"] = (("time", "x"), np.asarray(sol.film_content),
                                variable_attrs("film_content"))
    for name in SUMMARY_VARIABLES:
        data[name] = ("time", getattr(sol.summary, name), variable_attrs(name))
    length = result.contact_length_m
    data["contact_load_N"] = (
        "time",
        sol.load_per_length_N_per_m * length,
        variable_attrs("contact_load_N"),
    )
    data["entrainment_velocity_m_per_s"] = (
        "time",
        sol.entrainment_velocity_m_per_s,
        variable_attrs("entrainment_velocity_m_per_s"),
    )
    data["sliding_velocity_m_per_s"] = (
        "time",
        sol.sliding_velocity_m_per_s,
        variable_attrs("sliding_velocity_m_per_s"),
    )
    data["newton_iterations"] = ("time", sol.newton_iterations, variable_attrs("newton_iterations"))
    stage = result.stage
    attrs = {
        "title": "kneetribo transient mixed-EHL line contact",
        **run_attributes(result),
        "equivalent_radius_m": sol.contact.radius_m,
        "reduced_modulus_Pa": sol.contact.reduced_modulus_Pa,
        "viscosity_Pa_s": sol.contact.viscosity_Pa_s,
        "roughness_rms_m": sol.contact.roughness_rms_m,
        "asperity_set": stage.asperity_set_name if sol.contact.rough else "none",
        "asperity_source": sol.contact.asperity.source if sol.contact.rough else "",
        "solid_friction_coefficient": stage.solid_friction_coefficient,
        "reference_half_width_m": sol.scales.half_width_m,
        "reference_pressure_Pa": sol.scales.pressure_Pa,
    }
    for prefix, settings in (("solver_", sol.settings), ("time_", sol.time_settings)):
        for key, value in dataclasses.asdict(settings).items():
            attrs[prefix + key] = "none" if value is None else value
    attrs = {k: (int(v) if isinstance(v, bool) else v) for k, v in attrs.items()}
    return xr.Dataset(data_vars=data, coords=coords, attrs=attrs)


def run_attributes(result) -> dict:
    """What every file of one tribo run carries, whoever writes it (``kneetribo ehl
    transient``, a study's task file): the code version, the run's status and its headline
    numbers [SI]."""
    sol = result.solution
    return {
        "kneetribo_version": __version__,
        "completed": int(sol.completed),
        "message": sol.message,
        "contact_length_m": result.contact_length_m,
        "solid_friction_impulse_N_s": result.solid_friction_impulse_N_s,
        "solid_friction_energy_J": result.solid_friction_energy_J,
        "rejected_steps": sol.rejected_steps,
    }


def read_netcdf_attributes(path: str | Path) -> dict:
    """The global attributes of a NetCDF file, without opening it as a dataset.

    For checks that need a result file's attributes only (a study's resume check reads each
    task file's cache key): netCDF4 directly takes ~4 ms a file where
    :func:`xarray.open_dataset`, which also reads and indexes the coordinates, takes ~17 ms.

    Raises
    ------
    OSError
        The file is missing or not NetCDF.
    """
    import netCDF4

    with netCDF4.Dataset(path) as ds:
        return {name: ds.getncattr(name) for name in ds.ncattrs()}


def write_netcdf_atomic(dataset, path: str | Path) -> Path:
    """Write ``dataset`` to NetCDF at ``path`` atomically (see :mod:`kneetribo.io.atomic`).

    The file is written under Dask's synchronous scheduler: inside a Dask worker xarray
    would otherwise take a *distributed* lock for the HDF5 write (one round trip to the
    scheduler per file: a study's task file took 165 ms to write in a worker, 35 ms
    outside). The file is this process's own temporary file, so the process-local lock
    xarray then uses is enough.
    """
    return atomic_write(path, lambda tmp: _to_netcdf_locally(dataset, tmp))


def _to_netcdf_locally(dataset, path) -> None:
    try:
        import dask
    except ImportError:  # no Dask, no distributed lock
        dataset.to_netcdf(path, engine="netcdf4")
        return
    with dask.config.set(scheduler="synchronous"):
        dataset.to_netcdf(path, engine="netcdf4")


def finite_or_none(value) -> float | None:
    """JSON-friendly float: NaN/inf become ``None``."""
    value = float(value)
    return value if np.isfinite(value) else None
