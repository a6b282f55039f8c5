"""The job: validate, plan, prepare the store, run the missing blocks, summarise."""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import store
from .config import ConfigError, config_hash, validate
from .execute import BlockDone, DaskExecutor, SerialExecutor
from .plan import make_plan


def default_store(cfg: dict[str, Any]) -> str:
    """results/<sweep>-<hash>.zarr: the same command finds the same store (and resumes);
    a changed configuration gets a store of its own."""
    return str(Path("results") / f"{cfg['sweep']['name']}-{config_hash(cfg)[:10]}.zarr")


def _error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def run(cfg: dict[str, Any]) -> int:
    """Run the configured job; return the process exit code."""
    t_start = time.perf_counter()
    try:
        validate(cfg)
    except ConfigError as exc:
        return _error(str(exc))
    url = store.normalize(cfg["store"] or default_store(cfg))
    cl = cfg["cluster"]
    if cl["kind"] == "slurm" and cl["dry_run"]:
        from .cluster import slurm_cluster

        with slurm_cluster(cl) as cluster:
            print(cluster.job_script())
        return 0
    if cfg["action"] == "report":
        if not store.exists(url):
            return _error(f"`store` {url!r} does not exist; run the sweep first")
        code = summarise(url, cfg)
        print(f"report: {_report(url, cfg)}")
        return code

    plan = make_plan(cfg)
    existing = None
    if store.exists(url):
        if cfg["overwrite"]:
            if not store.is_cube(url):
                return _error(
                    f"`store` {url!r} exists but is not a cube made by this pipeline; "
                    "overwrite=true replaces only those: remove it yourself or choose "
                    "another store"
                )
            store.remove(url)
        else:
            try:
                existing = store.open_existing(url, cfg)
            except ConfigError as exc:
                return _error(str(exc))
            if existing is None:
                print(
                    f"the store at {url} was left before its completion record was written "
                    "(nothing had been computed): making it anew"
                )
                store.remove(url)
    if existing is None:
        store_id = store.create(url, plan, cfg)
        done = np.zeros(len(plan.blocks), dtype=np.int8)
    else:
        done, store_id = existing
    todo = [b for b in plan.blocks if not done[b.index]]
    runs_done = sum(b.n_runs for b in plan.blocks if done[b.index])
    runs_todo = sum(b.n_runs for b in todo)
    print(f"store: {url}")
    print(
        f"plan: {plan.kind} cube {dict(zip(plan.dims, plan.shape, strict=True))}, "
        f"{len(plan.blocks)} blocks, {plan.n_runs} runs"
    )
    print(
        f"found {len(plan.blocks) - len(todo)} of {len(plan.blocks)} blocks done "
        f"({runs_done} runs); computing {len(todo)} blocks ({runs_todo} runs)"
    )
    sys.stdout.flush()

    failed = 0
    compute = 0.0
    t_run = time.perf_counter()
    bar = None

    runs_computed = 0

    def on_done(r: BlockDone) -> None:
        nonlocal failed, compute, runs_computed
        failed += r.n_failed
        compute += r.seconds
        runs_computed += r.n_runs
        bar.update(r.n_runs)

    errors: list = []
    try:
        if cl["kind"] == "serial":
            bar = _progress(runs_todo, cfg["progress"])
            errors = SerialExecutor().run(url, store_id, plan, todo, cfg["solver"], on_done)
        else:
            import distributed  # noqa: F401 - configures its loggers on import

            from .cluster import open_client

            # Hydra sets the root logger to INFO; distributed's INFO lines drown the bar.
            for name in ["distributed", *logging.root.manager.loggerDict]:
                if name.startswith("distributed"):
                    logging.getLogger(name).setLevel(logging.WARNING)
            with open_client(cl) as client:
                n_workers = len(client.scheduler_info()["workers"])
                print(f"dask: {n_workers} workers, dashboard {client.dashboard_link}")
                sys.stdout.flush()
                t_run = time.perf_counter()
                bar = _progress(runs_todo, cfg["progress"])
                executor = DaskExecutor(client)
                errors = executor.run(url, store_id, plan, todo, cfg["solver"], on_done)
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        n = int(store.done_flags(url).sum())
        print(
            f"interrupted: {n} of {len(plan.blocks)} blocks are in {url}; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        return 130
    bar.close()
    seconds = time.perf_counter() - t_run
    rate = runs_computed / seconds if seconds > 0 else float("nan")
    print(
        f"computed {runs_computed} runs in {seconds:.1f} s ({rate:.0f} runs/s, warm-up "
        "included); "
        f"{failed} runs failed numerically (their status is in the cube)"
    )
    for index, exc in errors:
        print(f"error: block {index} raised {type(exc).__name__}: {exc}", file=sys.stderr)
    if todo:
        store.add_run_time(url, compute, time.perf_counter() - t_start)
    if not errors and (todo or not _consolidated(url)):
        store.finalize(url)
    code = summarise(url, cfg)
    if cfg["report"] and not errors:
        print(f"report: {_report(url, cfg)}")
    print(f"wall time {time.perf_counter() - t_start:.1f} s")
    if errors:
        print(
            f"{len(errors)} blocks did not complete; run the same command again to compute them",
            file=sys.stderr,
        )
        return 1
    return code


def _report(url: str, cfg: dict[str, Any]) -> Path:
    from .report import write_report

    return write_report(url, cfg, Path(cfg["report_dir"]) if cfg["report_dir"] else None)


def _consolidated(url: str) -> bool:
    import zarr

    return zarr.open_group(url, mode="r").metadata.consolidated_metadata is not None


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    # disable=None: on when stderr is a terminal, off in logs and pipes
    return tqdm(
        total=total,
        unit="run",
        disable=None if enabled else True,
        smoothing=0.05,
        mininterval=0.5,
        dynamic_ncols=True,
    )


def summarise(url: str, cfg: dict[str, Any]) -> int:
    import xarray as xr

    from .analysis import paper_sensitivity_text, robust_optimum, sensitivity_maximum

    ds = xr.open_zarr(url, consolidated=False)
    status = ds["status"].values
    run_mask = status >= 0
    print(
        f"cube: {url} ({int(run_mask.sum())} runs, {int((status > 0).sum())} not OK); "
        f"open it with xarray.open_zarr({url!r})"
    )
    if int(run_mask.sum()) == 0:
        return 0
    done = store.done_flags(url)
    if not done.all():
        print(
            f"partial cube: {int(done.sum())} of {len(done)} blocks done; the results below "
            "cover the designs computed so far (run the sweep again to finish it)"
        )
    if "case" in ds.dims:
        c_elec = cfg["sweep"]["c_elec"]
        print(f"optimum per case, E{{pi_elec}} <= {c_elec:g} W:")
        print(
            f"  {'case':<14} {'k_h1/m_h':>9} {'g (m)':>7} {'J = E{pi_imp} (W)':>18} "
            f"{'E{pi_elec} (W)':>14} {'paper':>15}"
        )
        for r in robust_optimum(ds, c_elec):
            paper = "" if r["paper"] is None else f"({r['paper'][0]:g}, {r['paper'][1]:g})"
            print(
                f"  {r['case']:<14} {r['stiffness_ratio']:9g} {r['gap']:7g} {r['J']:18.1f} "
                f"{r['E_pi_elec']:14.3f} {paper:>15}"
            )
    else:
        m = sensitivity_maximum(ds)
        if m["index"] is None:
            print("no run of this cube is OK: there is no maximum to report")
            return 0
        print(
            f"largest pi_imp {m['pi_imp']:.1f} W (pi_elec {m['pi_elec']:.3f} W) at "
            f"m_c/m_h {m['mass_ratio']:g}, k_h1/m_h {m['stiffness_ratio']:g}, "
            f"g {m['gap']:g} m, Delta {m['eccentricity']:.4g} m; the paper: "
            f"{paper_sensitivity_text('')}"
        )
    return 0
