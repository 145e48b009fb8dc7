"""Result files: atomic NetCDF writes and the attributes-only read of the resume check."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from kneetribo.io.results import read_netcdf_attributes, write_netcdf_atomic


def test_attributes_read_directly_are_xarrays(tmp_path):
    path = tmp_path / "task.nc"
    ds = xr.Dataset(
        {"load_N": ("percent", np.linspace(0.0, 1.0, 5))},
        attrs={"cache_json": '{"digest": "abc"}', "completed": 1, "wall_time_s": 1.25},
    )
    write_netcdf_atomic(ds, path)
    attrs = read_netcdf_attributes(path)
    with xr.open_dataset(path) as opened:
        assert attrs.keys() == opened.attrs.keys()
        for name, value in opened.attrs.items():
            assert attrs[name] == value
    assert attrs["cache_json"] == '{"digest": "abc"}' and float(attrs["wall_time_s"]) == 1.25


def test_a_missing_or_foreign_file_raises_oserror(tmp_path):
    with pytest.raises(OSError):
        read_netcdf_attributes(tmp_path / "missing.nc")
    garbage = tmp_path / "garbage.nc"
    garbage.write_bytes(b"this is not a NetCDF file\n" * 10)
    with pytest.raises(OSError):
        read_netcdf_attributes(garbage)


def test_a_write_in_a_dask_worker_takes_no_distributed_lock(tmp_path, monkeypatch):
    # xarray picks the HDF5 write lock by the active Dask scheduler: inside a worker a
    # distributed lock (a round trip to the scheduler per file, 165 vs 35 ms measured)
    distributed = pytest.importorskip("distributed")
    from xarray.backends import locks
    from xarray.backends import netCDF4_ as backend

    chosen = []
    real = backend.get_write_lock

    def spy(key):
        chosen.append(locks.get_dask_scheduler())
        return real(key)

    monkeypatch.setattr(backend, "get_write_lock", spy)
    ds = xr.Dataset({"load_N": ("percent", np.linspace(0.0, 1.0, 5))})
    with distributed.Client(
        processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None
    ) as client:
        client.submit(write_netcdf_atomic, ds, tmp_path / "task.nc", pure=False).result()
        # the same write without it, in the same worker: what it avoids
        client.submit(ds.to_netcdf, tmp_path / "plain.nc", engine="netcdf4", pure=False).result()
    assert chosen == ["threaded", "distributed"]
    with xr.open_dataset(tmp_path / "task.nc") as back:
        np.testing.assert_array_equal(back["load_N"].values, ds["load_N"].values)
