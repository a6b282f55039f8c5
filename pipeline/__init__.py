"""Sweeps of the vibro-impact model: planning, Dask execution and Zarr/xarray storage.

Not built yet: the solver (``solver``) is the foundation it will call through
``solver.simulate_batch``.
"""
