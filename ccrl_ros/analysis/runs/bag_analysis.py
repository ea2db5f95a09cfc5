"""One analysed run: the record :mod:`.bag_report` builds and :mod:`.report_html` and the
study render (below both, so that neither imports the other)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ccrl_ros.analysis.runs.advisor_session import AdvisorSection
from ccrl_ros.analysis.runs.audit_result import AuditResult
from ccrl_ros.analysis.runs.bag_episodes import Cell, EpisodeRow, RecordedRun


@dataclass
class BagAnalysis:
    """One analysed run: its records, measures, greedy path, audit and output files."""

    run: RecordedRun
    rows: list[EpisodeRow]
    measures: dict[str, Any]
    greedy_cells: list[Cell]
    audit: AuditResult | None
    out_dir: Path
    plots: list[str] = field(default_factory=list)
    advisors: AdvisorSection | None = None
    """The advisors' skill, human side and match (ccrl_ros.analysis.runs.advisor_session)."""
