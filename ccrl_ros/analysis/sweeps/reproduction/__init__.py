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
More: ``docs/modules.md``, "ccrl_ros.analysis.sweeps.reproduction".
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
