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
