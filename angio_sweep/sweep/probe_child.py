"""The probe's child process (``sweep.probe``): opens netCDF files one after another as xarray's netCDF4
backend does, and says how each went. Run as a script (``python probe_child.py``), never imported by the
product: it needs only netCDF4, so that it starts in a fraction of a second.

Protocol: the parent writes one JSON line per file, ``[path, read_data]``, then closes stdin. The child
prints ``ready`` once netCDF4 is imported, then for each file ``start <i>`` before touching it and
``ok <i>`` or ``error <i> <message>`` after (a Python-level error: the parent may open the file itself,
it fails cleanly). A file that crashes the library ends the child after its ``start``: the parent names
it and starts a new child for the files after it.
"""

import json
import sys


def _look(group, read_data: bool) -> None:
    """What ``xarray.open_dataset(engine="netcdf4")`` asks of a group, and with ``read_data`` every value."""
    for name in group.ncattrs():
        group.getncattr(name)
    for dim in group.dimensions.values():
        len(dim)
        dim.isunlimited()
    for name, var in group.variables.items():
        var.set_auto_maskandscale(False)
        var.set_auto_chartostring(False)
        var.dimensions, var.shape, var.dtype  # noqa: B018 - each is a call into the library
        var.filters()
        var.chunking()
        var.endian()
        for attr in var.ncattrs():
            var.getncattr(attr)
        if read_data or name in group.dimensions:  # xarray reads index coordinates when it opens a file
            var[...]
    for sub in group.groups.values():
        _look(sub, read_data)


def main() -> None:
    import netCDF4

    print("ready", flush=True)
    for i, line in enumerate(sys.stdin):
        path, read_data = json.loads(line)
        print("start", i, flush=True)
        try:
            with netCDF4.Dataset(path, mode="r") as nc:
                _look(nc, read_data)
        except Exception as err:  # noqa: BLE001 - any error the library raises is a clean one
            print("error", i, f"{type(err).__name__}: {err}".replace("\n", " ")[:300], flush=True)
        else:
            print("ok", i, flush=True)


if __name__ == "__main__":
    main()
