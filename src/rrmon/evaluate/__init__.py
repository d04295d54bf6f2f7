"""Study evaluation: many sessions in, the paper's results tables and figures out.

``evaluate(manifest, out, Options(...))`` runs every session of a manifest through
``rrmon.analysis.analyze`` on local worker processes or a Dask cluster, caches each
finished session, and writes ``sessions.csv``, ``windows.csv``, tables 1–5 and the
figures (see ``rrmon.evaluate.study``). ``rrmon.evaluate.grid`` writes the paper's full
study design with the simulator first.
"""

from rrmon.evaluate.study import Options, Summary, evaluate

__all__ = ["Options", "Summary", "evaluate"]
