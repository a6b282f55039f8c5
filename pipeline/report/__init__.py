"""The report package: one renderer per kind of report, on shared markdown helpers.

* ``markdown``: tables, images, numbers, the provenance section, a cube loaded with the
  configuration it records (``Cube``, ``load_cube``, ``recorded_config``);
* ``grid``: the grid studies' report (robust, sensitivity, or both side by side);
* ``reproduction``: the reproduction's document and the sentences that explain each
  difference from the paper.

Every number a renderer prints comes from the cubes, the configuration they record, or a
measurement; the study (``pipeline.studies``) chooses the renderer.  The adaptive and
Sobol studies' reports are in their packages (``pipeline.studies.adaptive.report``,
``pipeline.studies.sobol.report``), on the same helpers.
"""

from .markdown import Cube, load_cube, open_cube, recorded_config

__all__ = ["Cube", "load_cube", "open_cube", "recorded_config"]
