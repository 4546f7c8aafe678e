"""Writing a dataset as a netCDF4 file: xarray's encoding, netCDF4's writing, defined first and written after.

``write_netcdf`` is the run writer's (``runfile.write_run``): the file that ``to_netcdf`` writes, in a third of
its time.
"""

from __future__ import annotations

import numbers

import numpy as np
import xarray as xr
from xarray import conventions
from xarray.backends.common import ensure_dtype_not_object
from xarray.coding.strings import CharacterArrayCoder, EncodedStringCoder


def write_netcdf(ds: xr.Dataset, path, encoding: dict[str, dict]) -> None:
    """Write ``ds`` to ``path`` as ``ds.to_netcdf(path, engine="netcdf4", format="NETCDF4", encoding=encoding)``
    does (the same variables, dimensions, attributes, types, chunks, filters and fill values), in a third of its time.

    The variables go through xarray's own CF encoding (``_encoded``); what differs is the writing: xarray
    defines a variable and writes its data before defining the next, so netCDF-C leaves and re-enters
    define mode, rewriting the HDF5 metadata, once per variable (and goes through its file manager at
    every call). Here every dimension, variable and attribute is defined first and the data is written
    after, in one pass. ``tests/sweep/test_storage.py`` compares a file of each writer at the HDF5 level.
    """
    # deferred, start-up: loads netCDF4 (importing this module alone does not)
    import netCDF4

    _check_attrs(ds)
    variables, attrs = _encoded(ds, encoding)
    nc = netCDF4.Dataset(path, mode="w", clobber=True, diskless=False, persist=False, format="NETCDF4")
    try:
        for key, value in attrs.items():
            if _is_list_of_strings(value):
                nc.setncattr_string(key, value)
            else:
                nc.setncattr(key, value)
        sizes: dict[str, int] = {}
        for var in variables.values():
            sizes |= var.sizes
        for dim, size in sizes.items():
            nc.createDimension(dim, size)
        pending = []
        for name, var in variables.items():
            var_attrs = dict(var.attrs)
            fill_value = var_attrs.pop("_FillValue", None)
            nc_var = nc.createVariable(
                name, _nc4_datatype(var), var.dims, fill_value=fill_value, **_create_args(name, var.encoding)
            )
            nc_var.setncatts(var_attrs)
            nc_var.set_auto_maskandscale(False)  # the data is encoded already (as xarray writes it)
            nc_var.set_auto_chartostring(False)
            pending.append((nc_var, var))
        for nc_var, var in pending:
            nc_var[...] = np.asarray(var.values)
    finally:
        nc.close()


_CREATE_DEFAULTS = {
    "zlib": False,
    "complevel": 4,
    "shuffle": True,
    "fletcher32": False,
    "contiguous": False,
    "chunksizes": None,
    "endian": "native",
    "least_significant_digit": None,
}


def _create_args(name: str, encoding: dict) -> dict:
    """netCDF4 ``createVariable`` keywords from a variable's encoding, with xarray's defaults."""
    encoding = {k: v for k, v in encoding.items() if k not in ("source", "original_shape", "_FillValue")}
    unknown = set(encoding) - set(_CREATE_DEFAULTS)
    if unknown:
        raise ValueError(
            f"unexpected encoding for variable {name!r}: {sorted(unknown)} "
            f"(write_netcdf takes {sorted(_CREATE_DEFAULTS)})"
        )
    return {**_CREATE_DEFAULTS, **encoding}


def _nc4_datatype(var: xr.Variable) -> np.dtype:
    if var.dtype.kind not in "iufcS":
        raise ValueError(f"unsupported dtype for a netCDF4 variable: {var.dtype}")
    return var.dtype


def _is_list_of_strings(value) -> bool:
    arr = np.asarray(value)
    return arr.dtype.kind in "US" and arr.size > 1


_ATTR_TYPES = (str, numbers.Number, np.ndarray, np.number, list, tuple, bytes)


def _check_attrs(ds: xr.Dataset) -> None:
    """The attribute names and types netCDF takes (xarray's check before writing: bool is a Number there too)."""
    for attrs in (ds.attrs, *(var.attrs for var in ds.variables.values())):
        for key, value in attrs.items():
            if not isinstance(key, str) or not key:
                raise ValueError(f"invalid attribute name {key!r}: a non-empty string is needed in a netCDF file")
            if not isinstance(value, _ATTR_TYPES):
                raise TypeError(
                    f"invalid value for attribute {key!r}: {value!r} (a netCDF attribute is a number, "
                    "a string, an array or a list of them)"
                )


def _encoded(ds: xr.Dataset, encoding: dict[str, dict]) -> tuple[dict[str, xr.Variable], dict]:
    """The variables and attributes of ``ds`` encoded as ``to_netcdf`` encodes them for netCDF4: CF (fill
    values, coordinates attributes, times), no object dtype, native byte order, strings as characters."""

    variables, attrs = conventions.encode_dataset_coordinates(ds)
    for name, enc in encoding.items():
        variables[name].encoding = dict(enc)
    variables, attrs = conventions.cf_encoder(variables, attrs)
    out = {}
    for name, var in variables.items():
        var = ensure_dtype_not_object(var, name=name)
        if var.dtype.byteorder not in "=|":
            var = xr.Variable(
                var.dims,
                var.values.astype(var.dtype.newbyteorder("=")),
                var.attrs,
                {k: v for k, v in var.encoding.items() if k != "endian"},
            )
        for coder in (EncodedStringCoder(allows_unicode=True), CharacterArrayCoder()):
            var = coder.encode(var, name=name)
        if "dtype" in var.encoding:  # xarray's netCDF4 writer: only str (variable-length strings) is left here
            raise ValueError(
                f"variable {name!r}: encoding dtype {var.encoding['dtype']!r} is not written by "
                "write_netcdf (strings are written as characters: dtype 'S1')"
            )
        out[name] = var
    return out, attrs
