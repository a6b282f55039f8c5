"""The pipeline run as a user runs it, and what the tests compare: small sweeps, the CLI as
a subprocess, serial references, cubes compared value for value, time limits stretched by
the machine's load, a small disk of its own."""

from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from helpers.configs import make
from pipeline import cli, store

# A sweep whose blocks take long enough to be interrupted: the paper's RK4 for 2 s
# (about 0.2 s a block), 3 x 3 designs, 3 cases, 12 samples in chunks of 4
# (9 + 2 x 9 x 3 = 63 blocks).
SLOW_BLOCKS = 63


SLOW = [
    "sweep=smoke",
    "sweep.samples=12",
    "sweep.chunks.sample=4",
    "sweep.chunks.gap=1",
    "solver=paper_rk4",
    "solver.T=2.0",
    "report=false",
]


QUICK = ["sweep=smoke", "sweep.samples=4", "solver.T=1.0", "report=false"]


def run_pipeline(
    *overrides: str, timeout: float = 300, cwd: Path | None = None, env: dict | None = None
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *overrides],
        capture_output=True,
        text=True,
        timeout=scaled(timeout),
        cwd=cwd,
        env=env,
    )


def serial_reference(tmp_path: Path, *overrides: str) -> xr.Dataset:
    cfg = make(
        *overrides, "cluster=serial", f"store={tmp_path / 'reference.zarr'}", "progress=false"
    )
    assert cli.run(cfg) == 0
    return xr.open_zarr(cfg.store, consolidated=False).load()


def assert_same_cube(a: xr.Dataset, b: xr.Dataset) -> None:
    assert set(a.data_vars) == set(b.data_vars)
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    for name in a.coords:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def tree_digest(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(path.rglob("*")):
        if f.is_file():
            h.update(str(f.relative_to(path)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def wait_for_blocks(url: str, at_least: int, timeout: float = 120) -> int:
    t0, timeout = time.time(), scaled(timeout)
    while time.time() - t0 < timeout:
        try:
            n = int(store.done_flags(url).sum())
            if n >= at_least:
                return n
        except Exception:  # noqa: BLE001 - the store may not exist yet
            pass
        time.sleep(0.05)
    raise TimeoutError(f"fewer than {at_least} blocks done in {timeout} s")


def sigint_as_at_a_terminal() -> None:
    """In the child before it starts: SIGINT as a terminal delivers it.  A test suite
    started in the background (``cmd &`` in a non-interactive shell, as some CI runners do)
    inherits SIGINT ignored, and a Python that starts with SIGINT ignored never raises
    KeyboardInterrupt: Ctrl-C would then be tested against a process that cannot see it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@contextlib.contextmanager
def tmpfs(where: Path, size: str, *options: str):
    where.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", ",".join([f"size={size}", *options]), "tmpfs", str(where)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def scaled(seconds: float) -> float:
    """``seconds``, stretched by the machine's load per core (at least 1) and by
    ``VIBRO_RDO_TIME_SCALE`` (default 1): a limit that guards against a hang, not a
    measure of speed."""
    load = os.getloadavg()[0] / (os.cpu_count() or 1)
    return seconds * max(1.0, load) * float(os.environ.get("VIBRO_RDO_TIME_SCALE", "1"))


def unsealed_root(url, drop=(), **values) -> None:
    """Rewrite the root attributes of the store at ``url`` by hand, without their seal, as
    a cube of an earlier format or one stopped before its last root write holds them:
    ``drop`` removed, ``values`` set."""
    import zarr

    root = zarr.open_group(str(url), mode="r+", use_consolidated=False)
    attrs = {k: v for k, v in root.attrs.items() if k not in ("seal", *drop)}
    attrs.update(values)
    root.attrs.clear()
    zarr.open_group(str(url), mode="r+", use_consolidated=False).attrs.update(attrs)
