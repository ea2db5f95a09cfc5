"""``ccrl analyze BAG [BAG ...] --out DIR``: measures, plots and a report from recorded runs.

Reads rosbag2 (MCAP) folders with rosbags only -- no rclpy, no ROS installation -- and writes

``DIR/episodes.csv``
    one line per episode (columns: ``ccrl_ros.analysis.runs.bag_episodes``): steps, reached,
    mode, guided, helped steps, requests, advice answered / unavailable / ignored / rejected,
    IR, T_c, T_p, ML (before the episode) and ML after it. Floats are exact (``repr``).
``DIR/measures.json``
    every measure of the measure table (``ccrl_ros.core.measures``, ``MEASURES``), computed as
    the sweeps compute them: AR, HS, SP (under the session's ``sp_definition``; both
    variants too), the final greedy path length (the Q table replayed from the recorded
    transitions through ``core.learner.q_update``, argmax from the start), requests,
    rejection and convergence episodes (the first recorded episode of each mode), the
    episodes guided / refused after the refusal, the last helped episode, total steps and
    unavailable advice; then the audit's verdict.
    ``advisor_skill`` holds each advisor's skill estimated from its answers, its human side
    and (``ccrl analyze``, ``ccrl_ros.studies.advisor_match``) the collaboration that
    suits it (``ccrl_ros.analysis.runs.advisor_session``); "no advice recorded" without one.
``DIR/*.png``
    the plots of ``ccrl_ros.analysis.runs.bag_plots`` and ``advisor_*.png``.
``DIR/report.html``
    one self-contained page (``ccrl_ros.analysis.runs.report_html``).

With several bags each run's files go to ``DIR/<run>/`` (``<run>``: the bag folder's name,
or the session folder's for launcher bags named ``bag``), and ``DIR/runs.csv`` lists the
runs with their measures, ``DIR/comparison.csv`` the combinations (runs of equal
configuration but different seeds form one) with the table's measures shown in tables (SP
in %, mean HS and AR) and the Score of eq. (8) (``--w1``; normalised over all collaborative
runs, or per world, view and tau with ``--group paper`` as in the sweep tables).
One bag alone also gets ``DIR/runs.csv``.

Bad input is one line on stderr and exit status 2: not a bag, a bag of a newer rosbag2, a bag
without the run's topics (or with other types), no complete episode. A bag that misses
messages -- its head (a recorder started late), its tail (a recorder killed, a session
interrupted) or a middle part -- is analysed on every complete episode, with a warning on
stderr saying exactly which episodes or messages are missing; ``measures.json`` then says
``complete: false``, the episodes analysed and what is missing, and the measures are those of
the complete episodes. The final greedy path comes from the audit's Q table when the audit
could replay every transition (unrecorded actions rebuilt, see ``ccrl audit``), else from the
complete episodes' transitions alone (``greedy_exact: false``).
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ccrl_ros.analysis.sweeps import measures as paper_measures
from ccrl_ros.analysis.runs.advisor_plots import write_plots as write_advisor_plots
from ccrl_ros.analysis.runs.advisor_session import (NO_ADVICE, MatchHook,
                                                    advisor_section)
from ccrl_ros.analysis.runs.audit import audit_run
from ccrl_ros.analysis.runs.bag_analysis import BagAnalysis
from ccrl_ros.analysis.runs.bag_integrity import check_run, recorded_episodes
from ccrl_ros.analysis.runs.bag_episodes import (CSV_COLUMNS, EpisodeRow, RecordedRun,
                                                 load_run, ranges, run_label)
from ccrl_ros.core import measures as core_measures
from ccrl_ros.records import methods
from ccrl_ros.core.selftests import MODE_CONVERGED, MODE_REJECTED
from ccrl_ros.core.session import greedy_path_length
from ccrl_ros.errors import ConfigError

GROUPS = ('all', 'paper')


RUN_FACTS = (('episodes', 'episodes analysed'), ('of_episodes', "the session's episodes"),
             ('complete', 'complete'))
"""What a recording is, beside the measures: (key, label), as ``measure_sources`` names
them."""


def run_measures(run: RecordedRun, rows: Sequence[EpisodeRow], greedy_length: int
                 ) -> dict[str, Any]:
    """The facts of a recorded session's episodes and every measure of the table
    (``core.measures``), as plain values; rejected_at and converged_at are the first
    recorded episodes of those modes."""
    cfg = run.config
    optimal = run.world.optimal_length
    rejected = next((r.episode for r in rows if r.mode == MODE_REJECTED), 0)
    converged = next((r.episode for r in rows if r.mode == MODE_CONVERGED), 0)
    arrays = core_measures.SessionArrays(
        steps=[r.steps for r in rows], reached=[r.reached for r in rows],
        mode=[r.mode for r in rows], helped=[r.helped for r in rows],
        requests=[r.requests for r in rows], unavailable=[r.advice_unavailable for r in rows],
        per_step=methods.method(cfg.method.method).per_step, optimal_length=optimal,
        greedy_length=greedy_length, greedy_sp=cfg.sp_definition == 'greedy',
        rejected_at=rejected, converged_at=converged, episode=[r.episode for r in rows])
    values = core_measures.compute_measures(arrays)
    return {
        'episodes': len(rows), 'of_episodes': cfg.episodes, 'complete': run.complete,
        'analysed': ranges(r.episode for r in rows), 'missing': run.missing_text(),
        'sp_definition': cfg.sp_definition, 'optimal_length': optimal,
        **{m.name: m.python(values[m.name]) for m in core_measures.table()},
        'hs_by_advisor': [int(sum(col)) for col in zip(*run.helped_by())],
    }


def measure_labels() -> tuple[tuple[str, str], ...]:
    """The facts and the measures of a session (key, short label), as ``measure_sources``
    names them."""
    return RUN_FACTS + tuple((m.name, m.label) for m in core_measures.table())


def measure_sources(run: RecordedRun, m: dict[str, Any], configured: RecordedRun
                    ) -> dict[str, Any]:
    """Where the measures of a recording that disagrees with itself come from: ``run`` (read
    for the episode count the recording states) against ``configured`` (read for
    session_config's); per measure both values, and one line per measure that differs."""
    rows = configured.rows()
    q = configured.replay_q()
    alt = run_measures(configured, rows, configured.greedy_path(q)[1])
    n, n0 = run.config.episodes, configured.config.episodes
    labels = measure_labels()
    per = {key: {'used': m[key], 'session_config': alt[key]} for key, _l in labels}
    notes = [f'every measure is computed from the {n} episodes the rest of the recording '
             "states (decisions, summaries, the session's end), not from session_config's "
             f'{n0}']
    same = []
    for key, label in labels:
        if m[key] == alt[key]:
            same.append(label)
        else:
            notes.append(f'{label} {m[key]} over episodes {m["analysed"]} as recorded; '
                         f"{alt[key]} over session_config's {n0} episodes")
    if same:
        notes.append(f'{", ".join(same)}: the same from either source')
    return {'episodes_from': 'recording', 'recorded_episodes': n,
            'session_config_episodes': n0, 'per_measure': per, 'notes': notes}


def _csv_value(v: Any) -> str:
    if v is None:
        return ''
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_episodes_csv(rows: Sequence[EpisodeRow], path: Path) -> None:
    with open(path, 'w', newline='', encoding='utf-8') as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            d = r.as_dict()
            w.writerow([_csv_value(d[c]) for c in CSV_COLUMNS])


def read_episodes_csv(path: Path | str) -> pd.DataFrame:
    """``episodes.csv`` back as a DataFrame (booleans as bool, empty cells as NaN)."""
    df = pd.read_csv(path)
    for col in ('reached', 'guided', 'advice_rejected'):
        df[col] = df[col].astype(str).str.lower() == 'true'
    return df


def analyze_bag(path: Path | str, out_dir: Path | str, namespace: str | None = None,
                plots: bool = True, audit: bool = True, match: MatchHook | None = None
                ) -> BagAnalysis:
    """Everything ``ccrl analyze`` writes for one bag, into ``out_dir``; ``match(run,
    advisors, measures)`` may add what suits each advisor (ccrl_ros.studies.advisor_match)."""
    run = load_run(path, namespace=namespace)
    # A session_config that disagrees with the rest of the recording (bag_integrity).
    findings = check_run(run)
    recorded = recorded_episodes(run) if findings else None
    configured: RecordedRun | None = None
    if recorded is not None:
        # One source for every measure: the episodes the recording itself states (its
        # decisions, summaries, final status and logs agree), not session_config's count.
        configured, run = run, load_run(path, namespace=namespace, episodes=recorded)
    run.warnings += [f'{run.path}: inconsistent recording: {text}' for text in findings]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = run.rows()
    result = audit_run(run) if audit else None
    # The learner's own Q table: the audit's where it replayed every transition (unrecorded
    # moves rebuilt), else the complete episodes' transitions (exact if none is missing).
    exact = result is not None and result.q is not None
    q = result.q if result is not None and result.q is not None else run.replay_q()
    cells, length = run.greedy_path(q)
    core_length = greedy_path_length(q, run.transitions())
    assert core_length == length, (core_length, length)  # one definition of the greedy path
    m = run_measures(run, rows, length)
    m['greedy_exact'] = exact or run.complete
    if configured is not None:
        m['consistency'] = measure_sources(run, m, configured)
        run.warnings += [f'{run.path}: inconsistent recording: {text}'
                         for text in m['consistency']['notes']]
    if result is not None:
        m['audit'] = result.verdict()
    write_episodes_csv(rows, out / 'episodes.csv')
    advisors = advisor_section(run)
    if plots and advisors.advisors:
        advisors.plots = write_advisor_plots(advisors, str(out))
    if match is not None and advisors.status != NO_ADVICE:
        match(run, advisors, m)
    doc = {'bag': str(run.path), 'namespace': run.namespace, 'label': run.label,
           'config': run.config.to_mapping(), 'world': run.world.name, 'measures': m,
           'greedy_path': [list(c) for c in cells], 'warnings': run.warnings,
           'advisor_skill': advisors.as_dict()}
    (out / 'measures.json').write_text(json.dumps(doc, indent=1, default=_json_default) + '\n')
    analysis = BagAnalysis(run=run, rows=rows, measures=m, greedy_cells=cells, audit=result,
                           out_dir=out, advisors=advisors)
    if plots:
        from ccrl_ros.analysis.runs.bag_plots import write_plots
        analysis.plots = write_plots(run, rows, cells, length, str(out))
    return analysis


def _json_default(v: Any) -> Any:
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    return str(v)


# -- several runs ----------------------------------------------------------------------------

def combo_of(run: RecordedRun) -> dict[str, Any]:
    """The parameters that identify a combination (NaN where the method has none), as in
    ``analysis.sweeps.measures.COMBO_COLUMNS``."""
    cfg = run.config
    method = cfg.method.method
    nan = math.nan
    uses = methods.method(method).uses
    return {
        'method': method, 'world': run.world.name,
        'view': cfg.advisor.view if uses else '',
        'tau': cfg.advisor.tau if 'tau' in uses else nan,
        'lam': cfg.method.lam if 'lam' in uses else nan,
        'omega': cfg.method.omega if 'omega' in uses else nan,
        'psi': cfg.method.psi if 'psi' in uses else nan,
        'beta': cfg.learner.beta,
    }


def runs_table(analyses: Sequence[BagAnalysis]) -> pd.DataFrame:
    """One row per run (runs.csv): its label, bag, combination, seed, the facts of its
    episodes, every measure of the table, the optimal length and the audit's verdict."""
    names = ('episodes', 'of_episodes') + core_measures.names() + ('optimal_length',)
    rows = []
    for a in analyses:
        m = a.measures
        rows.append({'label': a.run.label, 'bag': str(a.run.path), **combo_of(a.run),
                     'seed': a.run.config.seed, **{k: m[k] for k in names},
                     'audit': m.get('audit', '')})
    return pd.DataFrame(rows)


def _params_text(r: pd.Series) -> str:
    from ccrl_ros.analysis.sweeps.labels import params_text
    return params_text(r, show_beta=True)


def comparison_table(runs: pd.DataFrame, w1: float = 0.5, group: str = 'all') -> pd.DataFrame:
    """Combinations of the runs with the measures shown in tables (SP %, HS, AR:
    ``core.measures.in_tables``) and the Score of eq. (8)."""
    w1 = paper_measures.check_weight(w1)
    if group not in GROUPS:
        raise ConfigError('group', f'got {group!r}, allowed one of {", ".join(GROUPS)}')
    keys = list(paper_measures.COMBO_COLUMNS)
    frame = runs.copy()
    shown = core_measures.in_tables()
    for m in shown:
        if m.summary == 'percent':
            frame[m.name] = frame[m.name].astype(np.float64) * 100.0
    combos = frame.groupby(keys, dropna=False, sort=False).agg(
        **{m.name: (m.name, 'mean') for m in shown}, sessions=('label', 'size'),
        runs=('label', lambda s: ', '.join(s))).reset_index()
    combos['parameters'] = combos.apply(_params_text, axis=1)
    collab = combos['method'].isin(paper_measures.COLLABORATIVE)
    combos['score'] = np.nan
    if collab.any():
        c = combos[collab]
        if group == 'all':
            bounds = {'sp_min': c['sp'].min(), 'sp_max': c['sp'].max(),
                      'hs_min': c['hs'].min(), 'hs_max': c['hs'].max()}
            lo_hi = {k: np.full(len(c), v) for k, v in bounds.items()}
        else:
            g = c.groupby(list(paper_measures.GROUP_COLUMNS), dropna=False)
            lo_hi = {'sp_min': g['sp'].transform('min'), 'sp_max': g['sp'].transform('max'),
                     'hs_min': g['hs'].transform('min'), 'hs_max': g['hs'].transform('max')}
        combos.loc[collab, 'score'] = paper_measures.score(
            c['sp'], c['hs'], lo_hi['sp_min'], lo_hi['sp_max'], lo_hi['hs_min'],
            lo_hi['hs_max'], w1)
    return combos


def _labels(paths: Sequence[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for p in paths:
        base = run_label(p)
        k = seen.get(base, 0) + 1
        seen[base] = k
        out.append(base if k == 1 else f'{base}_{k}')
    return out


def _bag_key(path: str) -> tuple[str, str | None]:
    """What makes two arguments the same recording: the bag folder they resolve to (a bag's
    .mcap names its folder; ``bag/.``, ``bag/../bag`` and links resolve alike), and the
    recording id its writer put at the start of its file (a copy of the folder keeps it)."""
    from ccrl_ros.bag.scan import recording_id
    p = Path(path).resolve()
    if p.is_file() and p.suffix == '.mcap':
        p = p.parent
    files = sorted(p.glob('*.mcap')) if p.is_dir() else []
    rid = None
    if files:
        try:
            rid = recording_id(files[0])
        except OSError:
            rid = None
    return str(p), rid


def distinct_bags(bags: Sequence[str]) -> tuple[list[str], list[str]]:
    """``bags`` with each recording once (the first time it is given), and one line per
    recording given more than once, naming how (``ccrl analyze`` prints them)."""
    kept: list[str] = []
    seen: dict[str, str] = {}      # resolved folder or recording id -> first argument
    again: dict[str, list[str]] = {}
    for bag in bags:
        folder, rid = _bag_key(bag)
        first = seen.get(folder) or (seen.get(f'id:{rid}') if rid else None)
        if first is not None:
            again.setdefault(first, []).append(bag)
            continue
        seen[folder] = bag
        if rid:
            seen[f'id:{rid}'] = bag
        kept.append(bag)
    notes = [f'{first}: given {len(more) + 1} times (also as {", ".join(more)}); the same '
             'recording, counted once' for first, more in again.items()]
    return kept, notes


def analyze(bags: Sequence[str], out_dir: str, namespace: str | None = None, w1: float = 0.5,
            group: str = 'all', plots: bool = True, audit: bool = True,
            html: bool = True, match: MatchHook | None = None
            ) -> tuple[list[BagAnalysis], pd.DataFrame | None]:
    """Analyse every bag into ``out_dir`` (see the module docstring)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError('out', f'{out} exists and is not a folder')
    w1 = paper_measures.check_weight(w1)
    bags, _notes = distinct_bags(bags)   # a run given twice would count twice in every mean
    labels = _labels(bags)
    analyses = []
    for bag, label in zip(bags, labels):
        target = out if len(bags) == 1 else out / label
        analyses.append(analyze_bag(bag, target, namespace=namespace, plots=plots or html,
                                    audit=audit, match=match))
    runs = runs_table(analyses)
    runs.to_csv(out / 'runs.csv', index=False)
    comparison = None
    if len(analyses) > 1:
        comparison = comparison_table(runs, w1, group)
        comparison.to_csv(out / 'comparison.csv', index=False)
    if html:
        from ccrl_ros.analysis.runs.report_html import render
        (out / 'report.html').write_text(render(analyses, comparison, runs, w1, group),
                                         encoding='utf-8')
    return analyses, comparison
