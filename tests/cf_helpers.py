"""The CF check shared by tests/simulation/test_cf.py and the regression runs."""

import xarray as xr


def undescribed(path) -> list[str]:
    """Variables and coordinates of a result.nc that lack ``units`` or ``long_name`` (a bounds
    variable takes its units from its coordinate, as CF says), and missing CF attributes."""
    problems = []
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        bounds = {ds[c].attrs["bounds"]: c for c in ds.variables if "bounds" in ds[c].attrs}
        for name in ds.variables:
            attrs = ds[name].attrs
            units = attrs.get("units", ds[bounds[name]].attrs.get("units") if name in bounds
                              else None)  # fmt: skip
            if units is None or not attrs.get("long_name"):
                problems.append(str(name))
        if ds.attrs.get("Conventions") != "CF-1.10":
            problems.append("Conventions")
        if (
            ds["time"].attrs.get("axis") != "T"
            or "x" in ds.coords
            and ds.x.attrs.get("axis") != "X"
        ):
            problems.append("axis")
    return problems
