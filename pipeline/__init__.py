"""Sweeps of the vibro-impact model: configuration, planning, execution on Dask (or in
process), Zarr/xarray cubes, analysis and the report.

The layers and what each module may import are in docs/ARCHITECTURE.md.  The solver is
used only through its public API (``solver.simulate_batch`` with a ``solver.SolverSpec``).
"""
