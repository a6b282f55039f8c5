"""Sweeps on S3, against a real S3 API: moto's server on loopback (``helpers.s3``).  The
pipeline reaches it as a user's would, through fsspec and s3fs, with the endpoint and the
credentials from the standard AWS environment variables (never the config file); the
workers are real Dask worker processes; the cube is reopened by plain xarray in a fresh
process."""

# ruff: noqa: F811 - the fixtures of helpers.s3, imported, are the tests' arguments
from __future__ import annotations

import pytest
from helpers.cluster import free_port
from helpers.runs import QUICK
from helpers.s3 import (  # noqa: F401 - fixtures
    assert_same_values,
    bucket,
    here,
    reference,
    reopen,
    run,
    s3_env,
    s3fs_of,
    values,
)

pytest.importorskip("s3fs")
pytest.importorskip("moto")


def test_a_sweep_on_s3_is_created_written_by_workers_resumed_and_reopened(
    s3_env, here, bucket, reference, tmp_path
):
    url = f"s3://{bucket}/c.zarr"
    local = [
        *QUICK,
        "cluster=local",
        "cluster.n_workers=2",
        "cluster.dashboard_address=:0",
        f"store={url}",
        f"report_dir={tmp_path / 'report'}",
    ]
    out = here(*local)
    assert out.returncode == 0, out.stderr
    assert "found 0 of 9 blocks done" in out.stdout and "computed 81 runs" in out.stdout
    assert_same_values(reopen(s3_env, url), reference)
    again = here(*local)
    assert again.returncode == 0 and "found 9 of 9 blocks done" in again.stdout, again.stderr
    fs = s3fs_of(s3_env)
    assert not fs.exists(f"{bucket}/c.zarr.lock")  # the lease is given back


def test_a_partial_resume_on_s3_with_many_chunks_per_directory(s3_env, here, bucket, reference):
    """Blocks beside one another in one directory of the object store, some lost: a resume
    lists them, computes the lost ones again and writes them (a listing cached in the
    process must not answer for the new chunks' sizes)."""
    url = f"s3://{bucket}/c.zarr"
    many = [*QUICK, "cluster=serial", "sweep.chunks.sample=1", f"store={url}"]
    assert here(*many).returncode == 0
    fs = s3fs_of(s3_env)
    lost = (
        sorted(fs.find(f"{bucket}/c.zarr/c_i/c"))[5:8]
        + sorted(fs.find(f"{bucket}/c.zarr/pi_imp/c"))[20:22]
    )
    fs.rm(lost)
    out = here(*many)
    assert out.returncode == 0 and "computing again" in out.stdout, out.stderr
    again = here(*many)
    assert again.returncode == 0 and "found 27 of 27 blocks done" in again.stdout, again.stderr
    assert_same_values(values(url), reference)


def test_an_unreachable_endpoint_or_missing_credentials_is_one_error_line(s3_env, bucket):
    """botocore's errors are not OSErrors: each is one `error:` line naming the store and
    what to set, exit 2, and nothing is written."""
    url = f"s3://{bucket}/d.zarr"
    keys = ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY")
    # no credentials file, profile or instance metadata to fall back on (and no network)
    isolated = {
        "AWS_SHARED_CREDENTIALS_FILE": "/nonexistent",
        "AWS_CONFIG_FILE": "/nonexistent",
        "AWS_EC2_METADATA_DISABLED": "true",
    }
    for env, says in [
        (
            {
                **s3_env,
                "AWS_ENDPOINT_URL": f"http://127.0.0.1:{free_port()}",
                "AWS_MAX_ATTEMPTS": "1",
            },
            "the object store cannot be reached (Could not connect to the endpoint URL",
        ),
        (
            {**{k: v for k, v in s3_env.items() if k not in keys}, **isolated},
            "no credentials for the object store (Unable to locate credentials); set "
            "AWS_ACCESS_KEY_ID",
        ),
    ]:
        out = run(env, *QUICK, "cluster=serial", f"store={url}")
        lines = [ln for ln in out.stderr.splitlines() if ln.strip() and not ln.startswith("[")]
        assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
        assert len(lines) == 1 and lines[0].startswith(f"error: `store` {url!r}: "), out.stderr
        assert says in lines[0]
    assert not s3fs_of(s3_env).ls(bucket)
