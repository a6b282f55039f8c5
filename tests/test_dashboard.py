"""The dashboard link is printed only when there is a dashboard, and it opens one (bokeh is
installed with the project): a real LocalCluster and a real `dask scheduler` on loopback."""

from __future__ import annotations

import re
import urllib.request

from test_pipeline import dask_cluster  # noqa: F401 - the fixture

from pipeline.config import ClusterConf
from pipeline.execute import open_executor


def _announced(conf: ClusterConf) -> str:
    lines: list[str] = []
    with open_executor(conf, announce=lines.append):
        pass
    (line,) = [ln for ln in lines if ln.startswith("dask: ")]
    return line


def test_the_printed_link_opens_the_dashboard():
    line = _announced(ClusterConf(kind="local", n_workers=1, dashboard_address="127.0.0.1:0"))
    m = re.fullmatch(r"dask: 1 workers, dashboard (http://127\.0\.0\.1:\d+/status)", line)
    assert m, line
    # the link is checked while the cluster is up: open it inside the executor
    with open_executor(ClusterConf(kind="local", n_workers=1,
                                   dashboard_address="127.0.0.1:0"),
                       announce=lines_into(seen := [])):  # fmt: skip
        link = seen[0].rsplit(" ", 1)[1]
        with urllib.request.urlopen(link, timeout=60) as page:
            body = page.read().decode()
    assert page.status == 200 and "needs bokeh" not in body and "Dask" in body


def lines_into(seen: list[str]):
    return seen.append


def test_no_link_when_the_scheduler_has_no_dashboard(dask_cluster):  # noqa: F811
    line = _announced(ClusterConf(kind="address", address=dask_cluster))
    assert line == "dask: 2 workers, no dashboard"
