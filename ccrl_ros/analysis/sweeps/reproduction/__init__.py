"""The reproduction report ``docs/reproduction.md``: our numbers beside the paper's (issue 2).

Only reads results; ``ccrl reproduction`` (studies/reproduction.py) runs the extra sweeps and
calls :func:`build_report`. The modules, in the order of the report:

* :mod:`.data`  the sweep directories, the shared lookups, the run's rules (:class:`Context`)
* :mod:`.run_sections`  the run (provenance) and how to regenerate it
* :mod:`.baseline_sections`  summary, autonomous baseline, the advisor alone, expert CCRL
* :mod:`.fig_data`, :mod:`.figs_sections`, :mod:`.figure`  Figs. 3 and 4
* :mod:`.tables_sections`  Tables I and II and why they differ
* :mod:`.statements_section`  the paper's other statements
* :mod:`.document`  the sections in order, the fit's section kept, the file written

Numbers and quotes: :mod:`ccrl_ros.paper`; Markdown: :mod:`ccrl_ros.analysis.sweeps.markdown`.

The report is made by

    ccrl sweep config/sweeps/reproduction.yaml --out DIR
    python -m ccrl_ros.studies.reproduction DIR --run-extras --out docs/reproduction.md

(``ccrl_ros.studies.reproduction`` runs the extra sweeps, then calls ``build_report``)
reads a sweep directory (``sessions.parquet``, ``curves.npz``, ``run.json``, see
``ccrl_ros.engine.sweep``) and the extra sweeps in ``DIR/extras/NAME``, and writes a
Markdown report with the paper's numbers (``ccrl_ros.paper``, each with the place in the
paper it comes from) beside ours: the autonomous baseline, the advisor alone (Fig. 1), expert
CCRL, the shapes of Figs. 3 and 4, Tables I and II, the paper's comparative statements, and an
explanation of every difference. Every number of ours is computed from the sweep files with
``.measures``, ``.tables`` and ``.stats``; nothing of ours is typed in. Every verdict of the prose
("above", "agrees", "nearer", "the shape of Fig. 3") is computed from those numbers and
``ccrl_ros.paper``, so other data gives another, true sentence.

Both definitions of SP are shown side by side (``SessionConfig.sp_definition``): *final*, the
session's last episode took the optimal number of steps (the default), and *greedy*, the
final greedy policy walks an optimal path (recorded for every session as ``sp_greedy``).

The extra sweeps (``EXTRA_NAMES``) are derived from DIR's resolved sweep (``run.json``): the
same seed, replications, sessions, episodes and rule overrides, on a small grid each, so their
sessions are paired with DIR's (common random numbers; a combination that is also in DIR gives
identical sessions). ``--run-extras`` runs those that are missing (``--force-extras``: all) with
DIR's engine; without it the report uses the extras that exist and says which are missing.

Choices:

* The tables' 'All levels' row averages over the advisor levels the paper's tables show (0.01,
  0.1, 0.3, 1); the novice level 0.9, swept as well, gets a block of its own. The Score groups
  are one (world, view, tau), so dropping 0.9 changes no other block.
* Best combinations are picked by the Score with the default SP (final episode), as in
  ``tables.md``; the greedy SP shown beside it is that of the same combination.
* Figs. 3 and 4 use the sweep's Lambda nearest 0.05, Omega = inf and Omega = 1 (else the
  smallest finite Omega), as ``.plots`` does.
"""
from __future__ import annotations

from ccrl_ros.analysis.sweeps.reproduction.data import (EXTRA_NAMES, EXTRAS_DIR, Context,
                                                        SweepData, _nearest, _read_json,
                                                        load_sweep_data, one, select)
from ccrl_ros.analysis.sweeps.reproduction.document import (FIT_BEGIN, FIT_END, SECTIONS,
                                                            _keep_fit, build_report, load_context,
                                                            render)
from ccrl_ros.paper import PAPER_CLAIMS, PAPER_TABLES

__all__ = ['EXTRA_NAMES', 'EXTRAS_DIR', 'Context', 'SweepData', '_nearest', '_read_json',
           'load_sweep_data', 'one', 'select', 'FIT_BEGIN', 'FIT_END', 'SECTIONS', '_keep_fit',
           'build_report', 'load_context', 'render', 'PAPER_CLAIMS', 'PAPER_TABLES']
