"""The report's assembly: the sections in order, the fit's section kept, the file written."""
from __future__ import annotations

import os

from ccrl_ros.analysis.sweeps.reproduction.baseline_sections import (section_autonomous,
                                                                     section_expert, section_fig1,
                                                                     section_summary)
from ccrl_ros.analysis.sweeps.reproduction.data import (EXTRA_NAMES, EXTRAS_DIR, Context,
                                                        SweepData, load_sweep_data)
from ccrl_ros.analysis.sweeps.reproduction.figs_sections import section_figs
from ccrl_ros.analysis.sweeps.reproduction.figure import write_figures
from ccrl_ros.analysis.sweeps.reproduction.run_sections import (section_provenance,
                                                                section_regenerate)
from ccrl_ros.analysis.sweeps.reproduction.statements_section import section_statements
from ccrl_ros.analysis.sweeps.reproduction.tables_sections import our_blocks, section_tables
from ccrl_ros.analysis.sweeps.stats import ALPHA

FIT_BEGIN = '<!-- fit: the section written by `ccrl fit` (ccrl_ros/fit); kept as it is -->'
FIT_END = '<!-- fit: end -->'
"""The markers of the fit's section, which a regenerated report keeps (:func:`_keep_fit`)."""

SECTIONS = (section_provenance, section_summary, section_autonomous, section_fig1,
            section_expert, section_figs, section_tables, section_statements,
            section_regenerate)


def _keep_fit(old: str, new: str) -> str:
    """``new`` with the fit's section of ``old`` (if any) before its '## Regenerating'."""
    if FIT_BEGIN not in old or FIT_END not in old:
        return new
    block = FIT_BEGIN + old.split(FIT_BEGIN, 1)[1].split(FIT_END, 1)[0] + FIT_END
    marker = '\n## Regenerating'
    if marker not in new:
        return new.rstrip('\n') + '\n\n' + block + '\n'
    head, tail = new.split(marker, 1)
    return head.rstrip('\n') + '\n\n' + block + '\n' + marker + tail


def load_context(main_dir: str, doc_dir: str, figures_dir: str | None = None,
                 w1: float = 0.5, alpha: float = ALPHA, command: str = '') -> Context:
    """The sweep in ``main_dir`` and its extras, analysed for the sections."""
    main = load_sweep_data(main_dir, w1)
    extras: dict[str, SweepData] = {}
    missing = []
    for name in EXTRA_NAMES:
        path = os.path.join(main_dir, EXTRAS_DIR, name)
        if os.path.exists(os.path.join(path, 'sessions.parquet')):
            extras[name] = load_sweep_data(path, w1)
        else:
            missing.append(name)
    return Context(main=main, extras=extras, missing=missing, alpha=alpha,
                   fig_dir=figures_dir, doc_dir=doc_dir, command=command, figures=[],
                   blocks=our_blocks(main, alpha))


def render(ctx: Context) -> str:
    """The report's Markdown (without the fit's section)."""
    lines: list[str] = []
    for section in SECTIONS:
        lines += section(ctx)
    return '\n'.join(lines).rstrip('\n') + '\n'


def build_report(main_dir: str, out: str, figures_dir: str | None = None, w1: float = 0.5,
                 alpha: float = ALPHA, command: str = '') -> str:
    """Write the report for the sweep in ``main_dir`` (and its extras) to ``out``."""
    doc_dir = os.path.dirname(os.path.abspath(out))
    ctx = load_context(main_dir, doc_dir, figures_dir, w1, alpha,
                       command or f'ccrl reproduction {main_dir} '
                       f'--out {out}')
    ctx.figures = write_figures(ctx)
    text = render(ctx)
    if os.path.exists(out):
        with open(out, encoding='utf-8') as fh:
            text = _keep_fit(fh.read(), text)
    os.makedirs(doc_dir, exist_ok=True)
    tmp = out + '.partial'
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(text)
    os.replace(tmp, out)
    return out
