"""``ccrl sweep CONFIG.yaml --out DIR``: run a sweep (:mod:`ccrl_ros.engine.sweep`), then write
its report (:mod:`ccrl_ros.analysis.sweeps.tables`: ``DIR/tables.md`` and the figures).

The engine runs the sessions and writes the result files; the report is written here, above
both the engine and the analysis, so that neither imports the other's layer above it. The
options and the result files: ``docs/sweeps.md``; the verb's options: ``cli/sweep.py``.
"""
from __future__ import annotations

import sys
import time

from ccrl_ros.analysis.sweeps import tables
from ccrl_ros.engine.sweep import (SweepPlan, SweepSummary, check_engine,
                                   check_scheduler)
from ccrl_ros.engine.sweep import run as sweep_run
from ccrl_ros.engine.sweep.store import _write_run_json, sweep_lock


def run_sweep(plan: SweepPlan, out_dir: str, engine: str = 'numba', chunk: int | None = None,
              progress: bool = True, report: bool = True, force: bool = False,
              scheduler: str | None = None, resume: bool = False) -> SweepSummary:
    """:func:`ccrl_ros.engine.sweep.run_sweep`, then (``report``) the tables and figures;
    the report's time goes to run.json. DIR stays locked until the report is written."""
    check_engine(engine)
    if scheduler is not None:
        check_scheduler(scheduler)
    with sweep_lock(out_dir, resume, force):
        return _run_and_report(plan, out_dir, engine, chunk, progress, report, force,
                               scheduler, resume)


def _run_and_report(plan: SweepPlan, out_dir: str, engine: str, chunk: int | None,
                    progress: bool, report: bool, force: bool, scheduler: str | None,
                    resume: bool) -> SweepSummary:
    summary = sweep_run.run_sweep(plan, out_dir, engine=engine, chunk=chunk, progress=progress,
                                  force=force, scheduler=scheduler, resume=resume)
    if report and 'variants' in plan.mapping:
        # The Tables I/II report groups sessions by the grid's columns, which several
        # variants share: its own analysis reads such a sweep (docs/sweeps.md).
        print('ccrl sweep: a sweep of variants gets no Tables I/II report (docs/sweeps.md)',
              file=sys.stderr)
        report = False
    if report:
        t0 = time.perf_counter()
        tables.write_report(out_dir)
        summary.report_seconds = time.perf_counter() - t0
        _write_run_json(plan, summary)
    return summary


if __name__ == '__main__':   # the command line moved to ccrl_ros/cli/ (issue 25)
    raise SystemExit('python -m ccrl_ros.studies.sweep is now '
                     'ccrl sweep (python -m ccrl_ros.cli sweep)')
