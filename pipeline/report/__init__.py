"""The report helpers every study's report is written with.

* ``markdown``: tables, images, numbers, the provenance section, a cube loaded with the
  configuration it records (``Cube``, ``load_cube``, ``recorded_config``).

Every number a report prints comes from the cubes, the configuration they record, or a
measurement.  Each study's report is in its package (``pipeline.studies.grid.report``,
with the reproduction's, ``pipeline.studies.adaptive.report``,
``pipeline.studies.sobol.report``); the study (``pipeline.studies``) chooses it.
"""

from .markdown import Cube, load_cube, open_cube, recorded_config

__all__ = ["Cube", "load_cube", "open_cube", "recorded_config"]
