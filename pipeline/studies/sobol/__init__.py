"""The Sobol study (docs/MODEL.md section 7), one package: its configuration (``conf``),
its layout and runs (``plan``), its job and the designs it takes from the answers a cube
records (``study``), its report (``report``) and its figure (``figures``).

The code version (``pipeline.provenance.DECIDING``) digests ``plan``: what decides a value.
"""

# what decides a value (pipeline.provenance digests these; the rest says it)
DECIDING = ("plan.py",)
