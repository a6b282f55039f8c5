"""The adaptive study's cube: dims case, design, sample (and round); designs and samples
are appended as the rounds go, and only the driver writes it.  It holds every run, every
decision (added, eliminated, why, by which design, in which round) and the answer.

Every chunk ends in a CRC-32C checksum, as the grid cube's do.  Its arrays come in groups
written together (the runs' variables; the designs' coordinates; the decisions; the
rounds' records), so a chunk that one array of a group has and another lacks is damage,
and so is a chunk that does not decode (a flipped bit, a truncation).  A resume finds
them (``scan``), names them, removes the chunk from every array of its group and computes
again what it held: the runs are computed again, and the designs, decisions and rounds are
written again as the rounds are replayed.  A run killed while the arrays grew leaves
arrays of different lengths along a dimension; the resume grows them all to the longest.
``check`` is the read-only side of both, for the report."""

from __future__ import annotations

import contextlib
import json
from typing import Any

import numpy as np

from ...config import Config
from ...store import tags
from ...store.base import (
    LAYOUT,
    StoreError,
    _cat,
    _fs,
    cube_meta,
    exists,
    layout_of,
    root_attrs,
    write_attrs,
)
from ...store.grid import Damage, _chunk_sizes, files, remove
from ...store.lifecycle import check_same, half_made, remove_cube
from ...store.lock import check_lease
from ...store.schema import (
    RESULTS,
    _codecs,
    case_coords,
    provenance,
    sampled_variables,
    variable_attrs,
)
from ...store.tags import writing
from .procedure import Procedure
from .records import CaseState, Key
from .selection import IN_PLAY, PENDING

LEFT_MEANINGS = "in_play beaten infeasible failed advanced"


DESIGN_COORDS = (
    ("stiffness_ratio", "float64", np.nan, "rad^2/s^2", "k_h1 / m_h (design)"),
    ("gap", "float64", np.nan, "m", "barrier gap g (design)"),
    ("lattice_k", "int64", -1, "1", "index of k_h1/m_h on the finest lattice"),
    ("lattice_g", "int64", -1, "1", "index of g on the finest lattice"),
    ("stage", "int8", -1, "1", "the stage that samples it: 0 screen, 1 select (fresh samples)"),
    ("level", "int8", -1, "1", "coarsest refinement level holding the design (written last)"),
)
DECISIONS = (  # (case, design)
    ("added_round", "int32", -1, "round the design entered play in this case (-1: never)"),
    ("left_round", "int32", -1, "round the design left play (-1: still in play or never)"),
    ("left", "int8", -1, f"how it left play: {LEFT_MEANINGS} (-1: never in play)"),
    ("beaten_by", "int64", -1, "the design (index) that beat it (-1: none)"),
    ("feasibility", "int8", -1, "0 pending, 1 feasible, 2 infeasible (-1: never in play)"),
    ("feasibility_round", "int32", -1, "round its feasibility was decided (-1: not yet)"),
)
ROUNDS = (  # (case, round)
    ("round_samples", "int32", -1, "samples per design in play after the round"),
    ("round_runs", "int64", -1, "runs used so far"),
    ("round_in_play", "int32", -1, "designs in play after the round"),
    ("round_level", "int8", -1, "refinement level of the round"),
    ("round_stage", "int8", -1, "the round's stage: 0 screen, 1 select"),
    (
        "round_within",
        "float64",
        np.nan,
        "the certifiable gap: max upper bound of J_i - J_leader over the rivals, W",
    ),
    (
        "round_pcs_estimate",
        "float64",
        np.nan,
        "a plug-in estimate of the probability of correct selection (not a guarantee)",
    ),
    ("round_J", "float64", np.nan, "the leader's J = E{pi_imp}, W"),
    ("round_J_lo", "float64", np.nan, "the leader's 95% interval of J, low, W"),
    ("round_J_hi", "float64", np.nan, "the leader's 95% interval of J, high, W"),
    ("round_leader", "int64", -1, "the leader (design index; -1: none declared feasible)"),
    ("round_certified", "int8", -1, "1 if the stop rule held"),
)
CHUNK_ROUNDS = 64
GROWING = ("design", "sample", "round")  # the dimensions the rounds append to


def data_of(sampled) -> tuple:
    """The (case, design, sample) arrays of a cube that stores these sampled inputs: the
    results, then the inputs (status written last)."""
    return RESULTS + sampled_variables(sampled)


def groups(sampled) -> tuple[tuple[str, ...], ...]:
    """Arrays written together; each dimension's coordinate is a group of its own."""
    return (
        tuple(v.name for v in data_of(sampled)),
        tuple(d[0] for d in DESIGN_COORDS),
        tuple(d[0] for d in DECISIONS),
        tuple(d[0] for d in ROUNDS),
        *((d,) for d in GROWING),
    )


def _sampled(root) -> tuple[str, ...]:
    return tuple(root.attrs.get("sampled", ("k_h1", "k_i", "c_i")))


def torn(root) -> list[str]:
    """The growing dimensions along which the arrays are not all of one length (a run
    killed while they grew)."""
    out = []
    for dim in GROWING:
        sizes = {
            arr.shape[(arr.metadata.dimension_names or ()).index(dim)]
            for _, arr in root.arrays()
            if dim in (arr.metadata.dimension_names or ())
        }
        if len(sizes) > 1:
            out.append(dim)
    return out


def scan(url: str, root) -> list[Damage]:
    """The chunks not as written: in a group, one that some of its arrays have and others
    lack (missing), and every one whose stored bytes are not those written at its place (a
    checksum that fails, a chunk cut short, one copied from elsewhere: ``tags.damage``).
    One listing per array, and the chunks read in one batch per array."""
    damage: list[Damage] = []
    fs, path = _fs(url)
    data, designs, decisions, *others = groups(_sampled(root))
    # the data last: which of its chunks must be there is read from the decisions
    for group in (designs, decisions, *others, data):
        listed = {name: _chunk_sizes(url, name) for name in group}
        # the chunks a whole group must hold, lost together from all its arrays: those of
        # every design written, and each design's first samples where it entered play
        want = _written(root, group, designs, decisions, data) if not damage else set()
        every = sorted(set().union(want, *listed.values()))
        for name in group:
            have = [key for key in every if key in listed[name]]
            damage += [Damage(-1, f"{name}/{key}", "missing") for key in every if key not in have]
            files = [f"{path.rstrip('/')}/{name}/{key}" for key in have]
            for key, stored in zip(have, _cat(fs, files), strict=True):
                if isinstance(stored, BaseException):
                    why: str | None = "missing"
                else:
                    why = tags.damage(f"{name}/{key}", stored)
                if why is not None:
                    damage.append(Damage(-1, f"{name}/{key}", why))
    return damage


def _written(root, group, designs, decisions, data) -> set[str]:
    """The chunk keys that every array of ``group`` holds once written: along the designs,
    every chunk up to the designs' length (the design coordinates, and each case's
    decisions); of the runs, the chunk of each design's first sample in every case it
    entered (a design's runs start at its first sample).  Other groups: none known."""
    n = int(root["design"].shape[0])
    if group not in (designs, decisions, data) or n == 0:
        return set()
    step = int(root[designs[0]].chunks[0])
    along = range(-(-n // step))
    if group == designs:
        return {f"c/{i}" for i in along}
    if group == decisions:
        return {f"c/{ci}/{i}" for ci in range(root[decisions[0]].shape[0]) for i in along}
    entered = np.asarray(root["added_round"][:]) >= 0
    step = int(root[data[0]].chunks[1])
    return {f"c/{ci}/{d // step}/0" for ci, d in zip(*np.nonzero(entered), strict=True)}


def case_axis(cases, sampled) -> dict[str, np.ndarray]:
    """The coordinates along the case axis as the configuration gives them: the case names
    and each sampled field's law (``cov_<field>``, ``law_<field>``)."""
    out = {"case": np.asarray([n for n, _ in cases], dtype=object)}
    for key, (values, _) in case_coords(cases, sampled).items():
        out[key] = np.asarray(values, dtype=object if key.startswith("law_") else np.float64)
    return out


def case_axis_damage(root, expected: dict[str, np.ndarray]) -> list[str]:
    """The case-axis coordinates of ``root`` not as the configuration gives them: changed,
    lost (read as their fill) or unreadable.  They follow from the configuration, so they
    are checked against it rather than against each other."""
    bad = []
    for name, want in expected.items():
        try:
            have = np.asarray(root[name][:])
        except Exception:  # noqa: BLE001 - missing or not decodable: named
            bad.append(name)
            continue
        if have.shape != want.shape or not all(
            str(a) == str(b) if want.dtype == object else float(a) == float(b)
            for a, b in zip(have, want, strict=True)
        ):
            bad.append(name)
    return bad


def recorded_case_axis(url: str, root) -> dict[str, np.ndarray]:
    """The case axis as the cube's own (sealed) recorded configuration gives it."""
    from ...config import load_recorded

    sweep = load_recorded(cube_meta(url).config).sweep
    return case_axis(tuple(sweep.selected_cases().items()), _sampled(root))


def check(url: str) -> None:
    """Raise ``StoreError``, naming them, if the adaptive cube at ``url`` has arrays of
    different lengths, chunks not as written, or case-axis coordinates not as its recorded
    configuration gives them (read-only: for the report)."""
    import zarr

    root = zarr.open_group(url, mode="r", use_consolidated=False)
    if bad := case_axis_damage(root, recorded_case_axis(url, root)):
        raise StoreError(
            f"`store` {url!r}: its case-axis coordinates {', '.join(bad)} are not as its "
            "recorded configuration gives them (changed or lost); run the same study again "
            "(not action=report) to write them again"
        )
    if dims := torn(root):
        raise StoreError(
            f"`store` {url!r} was stopped while it grew (its arrays have different lengths "
            f"along {', '.join(dims)}); run the same study again (not action=report) to "
            "repair it"
        )
    if damage := scan(url, root):
        raise StoreError(
            f"`store` {url!r}: {_named(damage)}; run the same study again (not "
            "action=report) to compute them again"
        )


def _named(damage: list[Damage], most: int = 4) -> str:
    return f"adaptive cube chunks not as written: {files(damage, most)}"


class AdaptiveCube:
    """The adaptive study's Zarr store: dims case, design, sample (and round); designs and
    samples are appended as the rounds go.  Only the driver writes it."""

    def __init__(self, url: str, names: list[str]):
        import zarr

        self.url = url
        self.root = zarr.open_group(writing(url), mode="r+", use_consolidated=False)
        self.names = names
        self._open: dict[str, Any] = {}  # name -> the array's one handle (``_array``)
        self._dims: dict[str, tuple[str, ...]] | None = None  # name -> its dimensions
        # What this driver has written, so that a round writes only what changed: the
        # length each growing dimension's coordinate is right at, each case's decisions
        # (its row of every decision array) and its number of round records, the events.
        self._coord_at: dict[str, int] = {}
        self._decided: dict[int, dict[str, np.ndarray]] = {}
        self._recorded: dict[int, int] = {}
        self._events: str | None = None
        self.keys: list[Key] = []
        self.index: dict[Key, int] = {}
        self.damage = self._repair()
        self.rewritten: list[str] = []  # case-axis coordinates written again (open_cube)
        lk, lg, st, lv = (
            np.asarray(self.root[n][:]) for n in ("lattice_k", "lattice_g", "stage", "level")
        )
        for i in range(len(lv)):
            if lv[i] < 0:
                break  # appended but never finished: taken again from here
            self._add(int(lk[i]), int(lg[i]), int(st[i]))

    def _repair(self) -> list[Damage]:
        """Remove every chunk not as written from each array of its group (what it held is
        computed or written again), then grow torn arrays to one length per dimension;
        return the damage found."""
        damage = scan(self.url, self.root)
        if damage:
            fs, path = _fs(self.url)
            group_of = {name: g for g in groups(_sampled(self.root)) for name in g}
            for d in damage:
                name, key = d.file.split("/", 1)
                for other in group_of[name]:
                    with contextlib.suppress(FileNotFoundError):
                        fs.rm_file(f"{path.rstrip('/')}/{other}/{key}")
            fs.invalidate_cache()
        for dim in GROWING:
            self._resize(dim, 0)
        return damage

    def _array(self, name: str):
        """An array to write: every chunk is stored, even one of fill values only, so that
        the arrays of a group hold the same chunks (``scan``).  Each is opened once (its
        metadata read once, a request on an object store) and resized through the same
        handle, which then knows its new shape: only this driver writes the store."""
        if name not in self._open:
            self._open[name] = self.root[name].with_config({"write_empty_chunks": True})
        return self._open[name]

    def _dimensions(self) -> dict[str, tuple[str, ...]]:
        if self._dims is None:
            self._dims = {
                name: tuple(arr.metadata.dimension_names or ()) for name, arr in self.root.arrays()
            }
        return self._dims

    def describe_damage(self) -> str:
        return _named(self.damage)

    def _add(self, k: int, g: int, stage: int) -> int:
        self.index[(k, g, stage)] = len(self.keys)
        self.keys.append((k, g, stage))
        return self.index[(k, g, stage)]

    def rewrite_case_axis(self, expected: dict[str, np.ndarray]) -> None:
        """Write again the case-axis coordinates not as the configuration gives them
        (``rewritten`` names them); the configuration is the cube's own (``check_same``)."""
        import zarr

        self.rewritten = case_axis_damage(self.root, expected)
        for name in self.rewritten:
            arr = self.root[name]
            if arr.shape != expected[name].shape:
                arr.resize(expected[name].shape)
            arr[:] = expected[name]
        if self.rewritten:
            self.root = zarr.open_group(writing(self.url), mode="r+", use_consolidated=False)

    @staticmethod
    def create(url: str, procedure: Procedure, cfg: Config) -> AdaptiveCube:
        import xarray as xr

        names = [n for n, _ in procedure.cases]
        nc = len(names)
        chunk_d = cfg.sweep.chunks.get("design", 32)
        chunk_s = cfg.sweep.chunks.get("sample", 256)
        coords: dict[str, Any] = {
            "case": xr.Variable(
                "case",
                np.asarray(names, dtype=object),
                {"long_name": "uncertainty case (docs/MODEL.md section 7)"},
            ),
            "design": xr.Variable("design", np.arange(0, dtype=np.int64), {"long_name": "design"}),
            "sample": xr.Variable(
                "sample",
                np.arange(0, dtype=np.int64),
                {"long_name": "Monte Carlo sample (the same draw everywhere)"},
            ),
            "round": xr.Variable("round", np.arange(0, dtype=np.int64), {"long_name": "round"}),
        }
        laws = case_coords(procedure.cases, procedure.sampled)
        for key, (values, attrs) in laws.items():
            coords[key] = xr.Variable("case", values, attrs)
        codecs = {"compressors": _codecs()}  # each chunk compressed, then checksummed
        enc: dict[str, Any] = {
            "case": codecs,
            "design": {"chunks": (chunk_d,), **codecs},
            "sample": {"chunks": (chunk_s,), **codecs},
            "round": {"chunks": (CHUNK_ROUNDS,), **codecs},
            **{key: codecs for key in laws},
        }
        for name, dtype, fill, units, long in DESIGN_COORDS:
            coords[name] = xr.Variable(
                "design", np.zeros(0, dtype), {"units": units, "long_name": long}
            )
            enc[name] = {"chunks": (chunk_d,), "fill_value": fill, **codecs}
        data = {}
        for v in data_of(procedure.sampled):
            data[v.name] = xr.Variable(
                ("case", "design", "sample"), np.zeros((nc, 0, 0), v.dtype), variable_attrs(v)
            )
            enc[v.name] = {"chunks": (1, chunk_d, chunk_s), "fill_value": v.fill, **codecs}
        for name, dtype, fill, long in DECISIONS:
            data[name] = xr.Variable(
                ("case", "design"), np.zeros((nc, 0), dtype), {"long_name": long}
            )
            enc[name] = {"chunks": (1, chunk_d), "fill_value": fill, **codecs}
        for name, dtype, fill, long in ROUNDS:
            data[name] = xr.Variable(
                ("case", "round"), np.zeros((nc, 0), dtype), {"long_name": long}
            )
            enc[name] = {"chunks": (1, CHUNK_ROUNDS), "fill_value": fill, **codecs}
        attrs = {
            "title": "vibro-impact adaptive robust optimisation",
            **provenance(cfg),
            "alpha": procedure.alpha,
            "rounds_max": sum(s.looks for s in procedure.stages),
            "looks": [s.looks for s in procedure.stages],
            "events": "{}",
            "sampled": list(procedure.sampled),
        }
        ds = xr.Dataset(data, coords, attrs)
        ds.to_zarr(writing(url), mode="w", consolidated=False, zarr_format=3, encoding=enc)
        import zarr

        # written last: the template is whole, and its arrays' metadata as made
        write_attrs(
            zarr.open_group(writing(url), mode="r+"),
            {LAYOUT: layout_of(url), "template": "complete"},
        )
        return AdaptiveCube(url, names)

    # -- growing the arrays

    def _resize(self, dim: str, size: int) -> None:
        """Grow every array along ``dim`` to ``size``, or to the longest of them if that is
        longer (a run killed while they grew), and make the dimension's coordinate right.
        The arrays grow at once (one round of metadata writes)."""
        growing = [
            (name, self._array(name), dims.index(dim))
            for name, dims in self._dimensions().items()
            if dim in dims
        ]
        n = max([size] + [arr.shape[ax] for _, arr, ax in growing])
        resizes = []
        for name, arr, ax in growing:
            if name != dim and arr.shape[ax] < n:
                shape = list(arr.shape)
                shape[ax] = n
                resizes.append(arr.async_array.resize(tuple(shape)))
        _at_once(resizes)
        if self._coord_at.get(dim) == n:
            return  # written (or found right) at this length by this driver
        coord = self._array(dim)
        want = np.arange(n, dtype=coord.dtype) + (dim == "round")  # rounds count from 1
        if coord.shape[0] != n or not np.array_equal(coord[:], want):
            coord.resize((n,))
            coord[:] = want
        self._coord_at[dim] = n

    def register(self, procedure: Procedure, keys: list[Key]) -> None:
        """Give new designs their index; their coordinates are stored before any run."""
        new = [k for k in keys if k not in self.index]
        if not new:
            return
        first = len(self.keys)
        for k in new:
            self._add(*k)
        self._resize("design", len(self.keys))
        sl = slice(first, len(self.keys))
        coords = [procedure.lattice.coords(k) for k in new]
        columns = {
            "stiffness_ratio": np.array([c[0] for c in coords]),
            "gap": np.array([c[1] for c in coords]),
            "lattice_k": np.array([k[0] for k in new], dtype=np.int64),
            "lattice_g": np.array([k[1] for k in new], dtype=np.int64),
            "stage": np.array([k[2] for k in new], dtype=np.int8),
        }
        _at_once([self._array(name).async_array.setitem(sl, v) for name, v in columns.items()])
        self._array("level")[sl] = np.array([procedure.lattice.level_of(k) for k in new], np.int8)

    def grow_samples(self, n: int) -> None:
        self._resize("sample", n)

    def write_points(self, where: tuple[np.ndarray, ...], values: dict[str, np.ndarray]) -> None:
        """Store runs at (case, design, sample) points: every variable, the status last (a
        run is stored once its status is)."""
        check_lease(self.url)  # a run that lost its store's lease stops here
        order = [v.name for v in data_of(_sampled(self.root)) if v.name != "status"] + ["status"]
        for name in order:
            arr = self._array(name)
            arr.set_coordinate_selection(where, np.asarray(values[name], dtype=arr.dtype))

    def stored_runs(self) -> dict[tuple[str, Key], tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The runs in the store, per case and design: the prefix of samples whose status
        is stored."""
        n = len(self.keys)
        out = {}
        if n == 0 or self.root["status"].shape[2] == 0:
            return out
        status = np.asarray(self.root["status"][:, :n, :])
        imp = np.asarray(self.root["pi_imp"][:, :n, :])
        elec = np.asarray(self.root["pi_elec"][:, :n, :])
        # a run is stored once its status is, and, if OK, its results are finite (a chunk
        # lost from the store reads back as its fill value: such runs are computed again)
        whole = (status > 0) | ((status == 0) & np.isfinite(imp) & np.isfinite(elec))
        for ci, case in enumerate(self.names):
            for d, key in enumerate(self.keys):
                row = whole[ci, d]
                m = int(np.argmin(row)) if not row.all() else len(row)
                if m:
                    out[case, key] = (imp[ci, d, :m], elec[ci, d, :m], status[ci, d, :m] == 0)
        return out

    def write_state(self, states: list[CaseState]) -> None:
        """Every decision and round record of the cases, and their event logs, as they are
        handed over: what changed since this driver last wrote them, at once."""
        check_lease(self.url)
        n_rounds = max((len(c.rounds) for c in states), default=0)
        self._resize("round", n_rounds)
        n = len(self.keys)
        writes, decided, recorded = [], {}, {}
        for c in states:
            ci = self.names.index(c.name)
            dec = {name: np.full(n, fill, dtype) for name, dtype, fill, _ in DECISIONS}
            for key, j in c.added.items():
                d = self.index[key]
                dec["added_round"][d] = j
                dec["left"][d] = IN_PLAY
                dec["feasibility"][d] = c.feasibility.get(key, PENDING)
                dec["feasibility_round"][d] = c.feasibility_round.get(key, -1)
                if key in c.left:
                    j_left, how, by = c.left[key]
                    dec["left_round"][d], dec["left"][d] = j_left, how
                    dec["beaten_by"][d] = self.index[by] if by is not None else -1
            before = self._decided.get(ci)
            if n and (
                before is None or any(not np.array_equal(before[k], v) for k, v in dec.items())
            ):
                # every array of the group, or none: they hold the same chunks
                writes += [
                    self._array(k).async_array.setitem((ci, slice(0, n)), v) for k, v in dec.items()
                ]
                decided[ci] = dec
            h = c.rounds[self._recorded.get(ci, 0) :]
            if h:
                lo = self._recorded.get(ci, 0)
                # each round_* array holds the field of each round's record of that name
                rows = {name: [getattr(x, name[6:]) for x in h] for name, *_ in ROUNDS}
                rows["round_leader"] = [-1 if x.leader is None else self.index[x.leader] for x in h]
                rows["round_certified"] = [int(x.certified) for x in h]
                for name, values in rows.items():
                    arr = self._array(name)
                    at = (ci, slice(lo, lo + len(h)))
                    writes.append(arr.async_array.setitem(at, np.asarray(values, dtype=arr.dtype)))
                recorded[ci] = len(c.rounds)
        _at_once(writes)
        self._decided.update(decided)
        self._recorded.update(recorded)
        events = json.dumps({c.name: list(c.events) for c in states})
        if events != self._events:
            write_attrs(self.root, {"events": events})
            self._events = events


def _at_once(operations: list) -> None:
    """Await zarr's operations (coroutines of its async arrays) together, in one trip to
    its event loop: on an object store their requests go out together."""
    if not operations:
        return
    import asyncio

    from zarr.core.sync import sync

    async def every() -> None:
        await asyncio.gather(*operations)

    sync(every())


def holds_runs(url: str) -> bool:
    """True if any chunk of the runs' status is in the store at ``url`` (a store stopped
    while its template was made holds none: its arrays are empty along the designs)."""
    fs, path = _fs(url)
    try:
        return bool(fs.find(f"{path.rstrip('/')}/status/c"))
    except OSError:
        return False


def resumable(url: str, *, overwrite: bool = False) -> bool:
    """True if ``open_cube`` will resume the store at ``url`` as it is (it makes nothing):
    a cube of ours whose template is complete (``check_usable`` has checked the rest)."""
    if overwrite or not exists(url) or half_made(url):
        return False
    return root_attrs(url).get("template") == "complete"


def open_cube(
    url: str, procedure: Procedure, cfg: Config, overwrite: bool
) -> tuple[AdaptiveCube, str]:
    """The study's store: new, resumed (same configuration and code), or refused."""
    if exists(url) and half_made(url):
        remove(url)  # stopped before its root's attributes: nothing was computed
        return AdaptiveCube.create(url, procedure, cfg), "remade"
    if exists(url):
        if overwrite:
            remove_cube(url)
        else:
            attrs = check_same(url, cfg)
            if attrs.get("template") == "complete":
                cube = AdaptiveCube(url, [n for n, _ in procedure.cases])
                cube.rewrite_case_axis(case_axis(procedure.cases, procedure.sampled))
                return cube, "resumed"
            if holds_runs(url):  # never made that way: not ours to drop
                raise StoreError(
                    f"`store` {url!r} holds computed runs, yet its root does not mark its "
                    "template complete (the `template` attribute is missing); nothing was "
                    "removed: restore the store's root zarr.json from a copy, set "
                    "overwrite=true to compute it anew, or choose another store"
                )
            remove(url)  # stopped while it was being made: nothing was computed
            return AdaptiveCube.create(url, procedure, cfg), "remade"
    return AdaptiveCube.create(url, procedure, cfg), "new"
