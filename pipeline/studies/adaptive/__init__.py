"""The adaptive study (docs/ADAPTIVE.md), one package: its configuration (``conf``), the
lattice of designs (``lattice``), the decisions on arrays (``selection``), the procedure
and its schedule (``procedure``), the runs in memory and in the cube (``runs``), the cube
(``cube``), the answer records (``records``), what it prints (``console``), its report
(``report``), its figures (``figures``), its job (``study``) and the procedure replayed on
dense data (``replay``).

The code version (``pipeline.provenance.DECIDING``) digests ``lattice``, ``selection``,
``procedure`` and ``runs``: what decides a value.  The rest says it.
"""

# what decides a value (pipeline.provenance digests these; the rest says it)
DECIDING = ("lattice.py", "selection.py", "procedure.py", "runs.py")
