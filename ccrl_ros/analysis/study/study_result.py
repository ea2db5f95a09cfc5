"""A study analysed: its sessions and what ``study.json`` and the report say; the record
:mod:`.study_report` builds and :mod:`.study_plots` and :mod:`.study_html` read (below all
three, so that none imports another in a circle)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ccrl_ros.analysis.advisor.advisor_fit import SkillEstimate
from ccrl_ros.analysis.runs.advisor_session import Call
from ccrl_ros.analysis.runs.bag_analysis import BagAnalysis


@dataclass
class StudySession:
    """One finished session of the study, analysed."""

    entry: dict[str, Any]
    """Its record in study_state.json."""
    analysis: BagAnalysis
    study: dict[str, Any] | None
    """The study fields its bag records (session_config)."""

    @property
    def calls(self) -> list[Call]:
        adv = self.analysis.advisors
        return list(adv.advisors[0].calls) if adv is not None and adv.advisors else []

    @property
    def estimate(self) -> SkillEstimate | None:
        adv = self.analysis.advisors
        return adv.advisors[0].estimate if adv is not None and adv.advisors else None


@dataclass
class StudyAnalysis:
    """Everything ``study.json`` and the report say."""

    name: str
    protocol: dict[str, Any]
    sessions: list[StudySession]
    doc: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    plots: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
