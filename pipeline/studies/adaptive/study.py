"""The adaptive study (docs/ADAPTIVE.md): rounds of runs and decisions on a lattice of
designs refined around the survivors, until the optimum per case is certified to the
target probability of correct selection or the budget is spent.  The procedure is
``procedure``; this is its job, summary and report."""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path

from ... import store
from ...analysis import PAPER_OPTIMUM
from ...cluster import ClusterError
from ...config import Config
from ...execute import StoreWriteFailed
from ...job import BlocksFailed, Interrupted, Progress, check_report_dir, say, write_report
from ..base import Study, cases_line, companion, study_executor
from . import console
from .conf import AdaptiveSweep
from .cube import check as check_cube
from .cube import open_cube, resumable
from .procedure import Procedure, answers_beside, make_procedure, run_rounds
from .records import answers
from .runs import RoundFailed, Runs


class AdaptiveStudy(Study):
    conf = AdaptiveSweep

    def plan(self, sweep: AdaptiveSweep) -> Procedure:
        return make_procedure(sweep)

    def run(self, cfg: Config) -> int:
        t_start = time.perf_counter()
        procedure = self.plan(cfg.sweep)
        url = store.normalize(cfg.store_path())
        if cfg.report:
            check_report_dir(url, cfg)
        with store.exclusive(url):
            store.check_usable(url, cfg, overwrite=cfg.overwrite)  # refusals before the cluster
            resumes = resumable(url, overwrite=cfg.overwrite)
            return self._run(cfg, procedure, url, t_start, resumes)

    def _run(
        self, cfg: Config, procedure: Procedure, url: str, t_start: float, resumes: bool
    ) -> int:
        try:
            with contextlib.ExitStack() as stack:
                executor = study_executor(
                    stack, cfg.cluster, resumes=resumes, method=cfg.spec.method
                )
                cube, origin = open_cube(url, procedure, cfg, cfg.overwrite)
                if origin == "remade":
                    print(
                        f"the store at {url} was left before its template was complete "
                        "(nothing had been computed): making it anew"
                    )
                if cube.damage:
                    print(f"{cube.describe_damage()}: computing again")
                if cube.rewritten:
                    print(
                        f"case-axis coordinates not as written: {', '.join(cube.rewritten)}: "
                        "written again from the configuration"
                    )
                print(f"store: {url} ({origin})")
                screen, select = procedure.stages[0], procedure.stages[-1]
                print(
                    f"plan: adaptive study, cases {', '.join(n for n, _ in procedure.cases)}; "
                    f"a screening of the {procedure.grid_size} grid designs "
                    f"({screen.sampling.points}-point units, {screen.looks} looks), a "
                    f"rescreening of those in contention and the refinement lattice around "
                    f"them ({procedure.lattice.levels} level(s)), then a selection "
                    f"({select.sampling.points}-point units, {select.looks} looks), each on "
                    f"fresh samples; indifference zone delta {cfg.sweep.indifference:g} W, "
                    "probability "
                    f"{cfg.sweep.pcs:g}, budget {procedure.max_runs} runs per case"
                )
                print(cases_line(procedure.cases))
                sys.stdout.flush()
                runs = Runs(
                    procedure,
                    cube,
                    executor,
                    cfg.spec,
                    progress=lambda total: Progress(total, cfg.progress, leave=False),
                )
                cases = run_rounds(
                    procedure,
                    runs,
                    say=say,
                    on_round=lambda cases: cube.write_state([c.state() for c in cases]),
                )
                # the paper's design of each case beside the answer, on the same samples
                optimum = answers_beside(procedure, runs, cases, PAPER_OPTIMUM)
                # the decisions over the designs that evaluation added (none in play): every
                # group then holds the chunks of every design, as a resumed cube's does
                cube.write_state([c.state() for c in cases])
            store.write_attrs(
                cube.root,
                {
                    "optimum": json.dumps({n: a.as_dict() for n, a in optimum.items()}),
                    "wall_seconds": time.perf_counter() - t_start,
                },
            )
            store.finalize(url)
        except KeyboardInterrupt:
            raise Interrupted(
                f"interrupted: the runs computed so far are in {url}; run the same command "
                "again to resume"
            ) from None
        except RoundFailed as exc:
            if isinstance(exc.__cause__, ClusterError):  # the cluster cannot go on: exit 2
                raise exc.__cause__ from None
            raise BlocksFailed(
                f"{exc}; the runs so far are kept: run the same command again to resume"
            ) from None
        except (store.StoreWriteError, OSError) as exc:  # a full disk, the store gone
            failed = StoreWriteFailed("the adaptive cube", exc)
            failed.args = (
                f"{failed}; the runs stored before it are kept: make room (or fix the store) "
                "and run the same command again",
            )
            raise failed from None
        console.print_answer(optimum, cfg.sweep)
        if cfg.report:
            print(f"report: {write_report(self, url, cfg)}")
        print(f"wall time {time.perf_counter() - t_start:.1f} s")
        return 0

    def check(self, url: str) -> None:
        store.check_format(url, self.kind)
        check_cube(url)

    def replicate_points(self, ds):
        """Per case and design: the points of a replicate of the stage that samples the
        design (the screening's ``screen_points``, the selection's ``points``), 1 for plain
        draws or a case without uncertainty."""
        import numpy as np
        import xarray as xr

        from ...report import recorded_config

        sweep = recorded_config(ds).sweep
        by_stage = np.array([sweep.screen_sampler.points, sweep.sampler.points])
        stage = np.asarray(ds["stage"].values)
        rows = [
            by_stage[np.clip(stage, 0, 1)]
            if sweep.case_table[str(c)].random
            else np.ones_like(stage)
            for c in ds["case"].values
        ]
        return xr.DataArray(
            np.stack(rows).astype(np.int64),
            dims=("case", "design"),
            coords={"case": ds["case"].values},
        )

    def partial(self, url: str) -> str | None:
        attrs = store.root_attrs(url)
        if "template" not in attrs or "optimum" in attrs:
            return None
        return "a partial cube: its study has not finished (run it again to resume)"

    def summarise(self, url: str) -> None:
        from ...report import recorded_config

        meta = store.cube_meta(url)
        if "optimum" not in meta.attrs:
            print(f"adaptive cube: {url} is unfinished: run the same study again to resume it")
            return
        sweep = recorded_config(meta.attrs).sweep
        console.print_answer(answers(meta), sweep)

    def report(self, url: str, outdir: Path) -> Path:
        """The adaptive report, beside the grid study's optimum if a robust cube made with
        the same solver settings is beside it."""
        from . import report as render

        return render.write(url, companion(url, "robust"), outdir)


ADAPTIVE = AdaptiveStudy()
