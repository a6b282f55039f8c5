"""The entry point: load the configuration, choose the study once (``pipeline.studies``),
run its job or its report.  Exit codes are mapped from exceptions in one place
(``exit_code``)."""

from __future__ import annotations

import contextlib
import sys
from typing import Any

from . import store
from .cluster import ClusterError
from .config import Config, ConfigError, load
from .execute import StoreWriteFailed
from .job import BlocksFailed, Interrupted, check_report_dir, write_report
from .location import is_local
from .studies.registry import study_of, study_of_cube

# The exceptions a job ends with, their exit codes (2: the input is wrong) and whether
# their message is an `error:` line.
EXIT_CODES: dict[type[BaseException], tuple[int, bool]] = {
    ConfigError: (2, True),
    store.StoreError: (2, True),
    ClusterError: (2, True),
    StoreWriteFailed: (1, True),
    BlocksFailed: (1, False),
    Interrupted: (130, False),
}


def exit_code(exc: BaseException) -> int:
    """Print the message of an exception that ends the job; return the exit code."""
    for kind, (code, is_error) in EXIT_CODES.items():
        if isinstance(exc, kind):
            print(f"{'error: ' if is_error else ''}{exc}", file=sys.stderr)
            return code
    raise exc


def main(raw: Any) -> int:
    """The entry point: a composed configuration (or a plain mapping) to an exit code."""
    import logging

    # zarr writes chunks in asyncio tasks; when one write fails (a full disk), the others'
    # failures are logged by asyncio as never retrieved, with their tracebacks, after the
    # run's own `error:` line has said what happened.
    logging.getLogger("asyncio").setLevel(logging.CRITICAL)
    # Hydra sets the root logger to INFO: the object store's client would say where it
    # found its credentials and endpoint before every run
    for name in ("botocore", "aiobotocore", "s3fs"):
        logging.getLogger(name).setLevel(logging.WARNING)
    try:
        cfg = load(raw)
    except ConfigError as exc:
        return exit_code(exc)
    try:
        return run(cfg)
    except Exception as exc:  # an object store's client error, or raised again
        if (error := store.object_store_error(exc, cfg.store_path())) is None:
            raise
        return exit_code(error)


def run(cfg: Config) -> int:
    """Run the configured job; return the process exit code."""
    try:
        if cfg.cluster.kind == "slurm" and cfg.cluster.dry_run:
            return print_job_script(cfg)
        if cfg.action == "list":
            from .studies.catalogue import print_listing

            return print_listing(cfg.store)
        study = study_of(cfg.sweep)
        if cfg.action == "report" and study.writes_cube:
            return report_only(cfg)
        if cfg.action == "export" and study.writes_cube:
            return export_only(cfg)
        return study.run(cfg)
    except tuple(EXIT_CODES) as exc:
        return exit_code(exc)


def print_job_script(cfg: Config) -> int:
    """``cluster.dry_run=true``: the job script and one line of what would be submitted;
    no scheduler is started."""
    from .cluster import job_script

    script, summary = job_script(cfg.cluster)
    print(script.rstrip("\n"))
    print(summary)
    return 0


@contextlib.contextmanager
def finished_cube(cfg: Config, what: str):
    """The cube at ``store`` and the study that made it (whatever the command's sweep),
    once its chunks are found as written, held for the read: no study writes it meanwhile,
    and one writing it now is told in one line (``store.exclusive``'s reader); ``what``:
    what would be done with it."""
    url = store.normalize(cfg.store_path())
    if not store.exists(url):
        raise ConfigError(f"`store` {url!r} does not exist; run the sweep first")
    with store.exclusive(url, reader=True):
        if not str(store.root_attrs(url).get("format", "")).startswith(store.FAMILY):
            raise store.StoreError(
                f"`store` {url!r} is not a cube made by this pipeline; there is nothing to {what}"
            )
        study = study_of_cube(url)
        study.check(url)
        yield url, study


def export_only(cfg: Config) -> int:
    """``action=export``: the cube at ``store`` as a table, one row per run computed
    (pipeline/export.py), at ``export_path`` or beside the store."""

    with finished_cube(cfg, "export") as (url, study):
        return _export(cfg, url, study)


def _export(cfg: Config, url: str, study) -> int:
    from pathlib import Path

    from . import export

    path = cfg.export_path or export.default_path(url, cfg.format)
    if "://" in str(path):  # an export is a file written here: no URL, not even file://
        raise ConfigError(
            f"`export_path` must be a local file (an export is written here); got {path!r}"
        )
    if Path(path).expanduser().is_dir():
        raise ConfigError(f"`export_path` must name a file, not a directory; got {path!r}")
    if is_local(url) and Path(path).expanduser().resolve().is_relative_to(Path(url).resolve()):
        raise ConfigError(
            f"`export_path` must be outside the store it exports ({url}); got {path!r}"
        )
    try:
        with study.reading(url):
            ds = export.open_cube(url)
            ds = export.with_replicates(ds, study.replicate_points(ds))
            rows, columns = export.write(ds, Path(path).expanduser(), cfg.format)
    except OSError as exc:
        raise ConfigError(
            f"`export_path` {path!r} cannot be written ({exc.strerror or exc})"
        ) from None
    partial = study.partial(url)
    print(f"export: {path} ({rows} rows, {columns} columns{f'; {partial}' if partial else ''})")
    return 0


def report_only(cfg: Config) -> int:
    """``action=report``: the report of the cube at ``store``, by the study that made it
    (whatever the command's sweep), once its chunks are found as written."""
    with finished_cube(cfg, "report") as (url, study):
        check_report_dir(url, cfg)
        with study.reading(url):
            study.summarise(url)
            print(f"report: {write_report(study, url, cfg)}")
    return 0
