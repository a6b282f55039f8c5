"""The store layer: Zarr v3 cubes through xarray, locally or at a URL (S3).

* ``base``: locations, filesystems, root attributes, the errors;
* ``lock``: one run at a time per store (a file lock, or an S3 lease);
* ``schema``: the variables, codecs and root attributes every cube has;
* ``grid``: the grid cube's template, block writes, completion record and damage;
* ``lifecycle``: ``open_for_run`` and ``check_usable``, the store's lifecycle for a run;
* ``tags``: every chunk's tag of its place.

The names below are the layer's interface; the rest of the pipeline imports this package
(``from pipeline import store``) and nothing inside it, but for a study whose cube has a
layout of its own (``pipeline.studies.adaptive.cube``), which builds it from these modules.
"""

from ..location import is_local, normalize
from .base import (
    FAMILY,
    StoreError,
    StoreReplaced,
    StoreWriteError,
    check_seal,
    check_writable_dir,
    consolidated,
    cube_meta,
    exists,
    finalize,
    is_cube,
    object_store_error,
    report_dir_for,
    root_attrs,
    write_attrs,
)
from .grid import (
    PROGRESS,
    RECORD_CHUNK,
    Damage,
    Opened,
    Record,
    Target,
    add_run_time,
    check_whole,
    chunk_key,
    create,
    describe,
    describe_coordinates,
    done_flags,
    mark_done,
    read_record,
    remove,
    template,
    undo,
    unreadable,
    variables,
    verify,
    write_block,
)
from .lifecycle import check_same, check_usable, open_existing, open_for_run, remove_cube
from .lock import LEASE_SECONDS, RENEW_SECONDS, LeaseLost, check_lease, exclusive, lease
from .schema import (
    COORD_ATTRS,
    RESULTS,
    SAMPLED,
    Variable,
    check_format,
    format_of,
    provenance,
    variable_attrs,
)

__all__ = [
    "COORD_ATTRS",
    "FAMILY",
    "check_format",
    "format_of",
    "LEASE_SECONDS",
    "PROGRESS",
    "RECORD_CHUNK",
    "RENEW_SECONDS",
    "RESULTS",
    "SAMPLED",
    "Damage",
    "LeaseLost",
    "Opened",
    "Record",
    "StoreError",
    "StoreReplaced",
    "StoreWriteError",
    "Target",
    "Variable",
    "add_run_time",
    "check_lease",
    "check_same",
    "check_usable",
    "check_whole",
    "check_writable_dir",
    "chunk_key",
    "consolidated",
    "cube_meta",
    "create",
    "describe",
    "describe_coordinates",
    "done_flags",
    "exclusive",
    "exists",
    "finalize",
    "is_cube",
    "check_seal",
    "lease",
    "mark_done",
    "is_local",
    "normalize",
    "object_store_error",
    "open_existing",
    "open_for_run",
    "provenance",
    "read_record",
    "remove",
    "remove_cube",
    "report_dir_for",
    "root_attrs",
    "template",
    "undo",
    "unreadable",
    "variable_attrs",
    "variables",
    "verify",
    "write_attrs",
    "write_block",
]
