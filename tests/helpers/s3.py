"""What the S3 tests share: moto's S3 server on loopback, started once per test module,
the standard AWS environment that points at it, a bucket per test, the pipeline run in
this process or in one of its own, and the cube's values read back."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from helpers.cluster import free_port
from helpers.runs import QUICK, serial_reference

pytest.importorskip("s3fs")
pytest.importorskip("moto")


@pytest.fixture(scope="module")
def s3_env():
    """moto's S3 server on 127.0.0.1 and the environment that points at it."""
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    env = {
        "AWS_ENDPOINT_URL": f"http://127.0.0.1:{port}",
        "AWS_ACCESS_KEY_ID": "testing",
        "AWS_SECRET_ACCESS_KEY": "testing",
        "AWS_DEFAULT_REGION": "us-east-1",
    }
    try:
        t0 = time.time()
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.time() - t0 > 60:
                    raise
                time.sleep(0.2)
        yield {**os.environ, **env}
    finally:
        server.terminate()
        server.wait(timeout=20)


def s3fs_of(env):
    import s3fs

    return s3fs.S3FileSystem(
        endpoint_url=env["AWS_ENDPOINT_URL"],
        key="testing",
        secret="testing",
        use_listings_cache=False,
    )


@pytest.fixture
def bucket(s3_env, request) -> str:
    name = f"b-{request.node.name.lower().replace('_', '-')[:40]}-{os.getpid()}"
    s3fs_of(s3_env).mkdir(name)
    return name


@pytest.fixture
def here(s3_env, monkeypatch, cli_run):
    """The pipeline's entry point in this process (``cli_run``), with the same standard AWS
    environment variables."""
    import s3fs

    for key, value in s3_env.items():
        if key.startswith("AWS_"):
            monkeypatch.setenv(key, value)
    # fsspec keeps one S3 filesystem per process for the same arguments, with the endpoint
    # it was made with: one made beside another module's moto server (gone now) would be
    # handed to this test
    s3fs.S3FileSystem.clear_instance_cache()
    yield cli_run
    s3fs.S3FileSystem.clear_instance_cache()


def values(url: str) -> dict:
    """The cube's values, read by xarray in this process."""
    ds = xr.open_zarr(url).load()
    return {k: ds[k].values.tolist() for k in ds.data_vars}


def run(env, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *overrides],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )


def reopen(env, url: str) -> dict:
    """The cube's values, read by plain xarray in a fresh process."""
    code = (
        "import json, sys, xarray as xr; ds = xr.open_zarr(sys.argv[1]); "
        "print(json.dumps({k: ds[k].values.tolist() for k in ds.data_vars}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, url], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def assert_same_values(values: dict, reference: xr.Dataset) -> None:
    assert set(values) == set(reference.data_vars)
    for name, got in values.items():
        np.testing.assert_array_equal(
            np.asarray(got, dtype=reference[name].dtype), reference[name].values, err_msg=name
        )


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> xr.Dataset:
    return serial_reference(tmp_path_factory.mktemp("ref"), *QUICK)
