"""The grid studies (docs/MODEL.md), one package: the robust study (every design of the
grid at Monte Carlo samples of each uncertainty case, ``robust``) and the sensitivity sweep
(every point of four deterministic grids, ``sensitivity``): their configurations
(``conf``), their layouts and runs (``plan``), their report (``report``: either or both
side by side) and the paper's figures 3-12 redrawn from their cubes (``figures``).  Their
job is the job of a plan of blocks (``pipeline.studies.blocks``).

The code version (``pipeline.provenance.DECIDING``) digests ``plan``: what decides a value.
"""

# what decides a value (pipeline.provenance digests these; the rest says it)
DECIDING = ("plan.py",)
