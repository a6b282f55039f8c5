"""Sobol indices of the uncertain inputs (docs/MODEL.md section 7): which uncertainty
matters, at one design per case (by default the case's robust optimum, from the cube that
records the answers to the same question: the main job's)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from ... import store
from ...analysis import Bound
from ...config import Config, ConfigError
from ...meta import CubeMeta
from ...plan import Plan
from ...provenance import differing_keys
from ...units import design as design_text
from ..blocks import GridStudy
from .conf import SobolSweep
from .plan import sobol_plan

RESULTS_DIR = Path("results")  # where the main job's cube is, by default


class SobolStudy(GridStudy):
    conf = SobolSweep

    def plan(self, sweep: SobolSweep) -> Plan:
        if missing := sweep.missing_designs():
            raise ConfigError(
                f"`sweep.designs` must give a design for {', '.join(missing)} (or leave it "
                "to the answers of the main job's cube)"
            )
        return sobol_plan(sweep)  # what it computes is decided there (the code version)

    def run(self, cfg: Config) -> int:
        return super().run(with_designs(cfg))

    def print_answer(self, ds) -> None:
        from ...analysis import sobol_indices

        idx = sobol_indices(ds)
        print(
            "Sobol indices (first order S1 and total ST, each with its 95% interval over "
            f"{int(idx['n_replicates'].max())} replicates):"
        )
        for case in idx["case"].values:
            k, g = (float(ds[c].sel(case=case)) for c in ("stiffness_ratio", "gap"))
            print(f"  {case} at {design_text(k, g)}:")
            for out in idx["output"].values:
                for f in idx["input"].values:
                    s = idx.sel(case=case, output=out, input=f)
                    if not bool(s["drawn"]):
                        continue
                    print(
                        f"    {out:<8} {f:<6} S1 {float(s.S1):6.3f} [{float(s.S1_lo):6.3f}, "
                        f"{float(s.S1_hi):6.3f}]  ST {float(s.ST):6.3f} "
                        f"[{float(s.ST_lo):6.3f}, {float(s.ST_hi):6.3f}]"
                    )

    def report(self, url: str, outdir: Path) -> Path:
        from . import report as sobol

        return sobol.write(url, outdir)


def _laws_of(sweep: SobolSweep, case: str) -> dict[str, dict]:
    laws = sweep.case_table[case]
    return {f: dataclasses.asdict(laws.law(f)) for f in laws.uncertain}


@dataclass(frozen=True)
class Source:
    """A cube that records answers, as a Sobol study would take its designs from it."""

    url: str
    meta: CubeMeta
    name: str  # as the user gave it, or as found in results/

    def bound(self) -> Bound | None:
        return None if self.meta.bound is None else Bound(*self.meta.bound)

    def describe(self) -> str:
        """``results/x.zarr (its study: KIND, E{pi_elec} <= 6 W)``."""
        bound = self.bound()
        return f"{self.name} (its study: {self.meta.kind}{f', {bound.text()}' if bound else ''})"

    def differs(self, sweep: SobolSweep, mine: dict, cases: list[str]) -> str | None:
        """What makes the cube's answers answers to another question than the study's for
        ``cases``: its constraint, a case's laws, its solver settings and model, or its fixed
        parameters; None if none does."""
        bound, ours = self.bound(), Bound.of_sweep(sweep)
        if bound is None or bound.text() != ours.text():  # the risk counts for a chance one
            theirs = bound.text() if bound else "no bound"
            return f"its constraint is {theirs} where this study's is {ours.text()}"
        rc = self.meta.result_config
        recorded = rc["sweep"].get("cases", {})
        for case in cases:
            if case not in recorded:
                return f"it has no case {case!r}"
            if recorded[case] != _laws_of(sweep, case):
                return f"its case {case!r} draws other laws"
        if keys := differing_keys(rc["solver"], mine["solver"], "solver"):
            return f"its solver settings or model differ ({', '.join(keys)})"
        fixed = (rc["sweep"].get("fixed"), mine["sweep"].get("fixed"))
        if keys := differing_keys(*fixed, "sweep.fixed"):
            return f"its fixed parameters differ ({', '.join(keys)})"
        return None


def sources(directory: Path) -> list[Source]:
    """The cubes in ``directory`` that record answers, newest first (whatever their name:
    what a cube records says what it is)."""
    found = []
    for cand in directory.glob("*.zarr"):
        try:
            meta = store.cube_meta(str(cand))
            if not meta.answers or not meta.designs():
                continue
        except Exception:  # noqa: BLE001 - not a cube, a damaged or an older one
            continue
        found.append((cand.stat().st_mtime, Source(str(cand), meta, str(cand))))
    return [s for _, s in sorted(found, key=lambda x: x[0], reverse=True)]


def with_designs(cfg: Config) -> Config:
    """The configuration with a design for every case: those given, then each missing
    case's answer in ``sweep.optimum_from`` or, without it, in the newest cube in results/
    that records answers to the same question (the same constraint, the case's laws, the
    solver settings, model and fixed parameters: the main job's cube).  The source is
    recorded as ``sweep.optimum_from``; one that answers another question is refused,
    naming both."""
    from ...provenance import result_config

    sweep = cfg.sweep
    missing = sweep.missing_designs()
    if not missing:  # every design given: no cube is read, so none is recorded as the source
        if sweep.optimum_from:
            print("designs: as given in sweep.designs (sweep.optimum_from is not read)")
            return dataclasses.replace(cfg, sweep=dataclasses.replace(sweep, optimum_from=None))
        return cfg
    mine = result_config(cfg)
    if sweep.optimum_from:
        url = store.normalize(sweep.optimum_from)
        if not store.exists(url):
            raise ConfigError(f"`sweep.optimum_from` {url!r} does not exist")
        try:
            source = Source(url, store.cube_meta(url), sweep.optimum_from)
            answers = source.meta.designs() if source.meta.answers else {}
        except (KeyError, ValueError) as exc:
            raise ConfigError(
                f"`sweep.optimum_from` {url!r} is not a cube with answers ({exc})"
            ) from None
        if why := source.differs(sweep, mine, missing):
            raise ConfigError(
                f"`sweep.optimum_from` {source.describe()} answers another question: {why}; "
                "choose a cube made as this study is configured, or give sweep.designs"
            )
        still = [c for c in missing if c not in answers]
        if still:
            raise ConfigError(
                f"`sweep.optimum_from` {source.describe()} has no answer for "
                f"{', '.join(still)}; give sweep.designs.{still[0]}=[1580,0.011]"
            )
    else:
        found = sources(RESULTS_DIR)
        matching = [s for s in found if s.differs(sweep, mine, missing) is None]
        usable = [s for s in matching if set(missing) <= set(s.meta.designs())]
        if not usable:
            if found:
                newest = found[0]
                lacking = [c for c in missing if c not in newest.meta.designs()]
                why = newest.differs(sweep, mine, missing) or (
                    f"it has no answer for {', '.join(lacking)}"
                )
                where = (
                    f"the newest cube with answers in {RESULTS_DIR}/, {newest.describe()}, "
                    f"answers another question: {why}"
                )
            else:
                where = f"no cube in {RESULTS_DIR}/ records answers"
            raise ConfigError(
                f"`sweep.designs` must give a design [k_h1/m_h, g] for {', '.join(missing)}: "
                f"{where} (run the main job first, `python -m pipeline`, name a cube in "
                f"sweep.optimum_from, or set sweep.designs.{missing[0]}=[1580,0.011])"
            )
        source = usable[0]
    answers = source.meta.designs()
    designs = {**{c: list(answers[c]) for c in missing}, **sweep.designs}
    print(
        "designs: "
        + "; ".join(f"{c} {design_text(*designs[c])}" for c in sweep.selected)
        + f" (the answers for {', '.join(missing)} of {source.describe()})"
    )
    sweep = dataclasses.replace(sweep, designs=designs, optimum_from=source.name)
    return dataclasses.replace(cfg, sweep=sweep)


SOBOL = SobolStudy()
