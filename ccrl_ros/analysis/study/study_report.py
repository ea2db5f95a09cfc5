"""``ccrl analyze DIR`` on a study folder: ``study.json``, ``report.html`` and the plots.

Every finished session's bag is analysed as ``ccrl analyze`` does one
(:func:`~ccrl_ros.analysis.runs.bag_report.analyze_bag`: SP, HS, AR, the advisor's answers). Per
participant the answers of all their sessions are pooled (episodes numbered on across the
sessions in the order they ran) for the advisor-skill fit of ``advisor_fit``: tau with its
interval, the best model, the drift test; each session's own fit is kept too. Per condition
and participant: SP, HS, AR and the Score of eq. 8 (normalised within the participant, as the
paper normalises within a tau); per condition their means, the Score normalised over the
conditions. Whether the condition matters: Friedman's test with the participant as block,
and a linear mixed model (statsmodels; participant as random intercept, likelihood-ratio
test of the condition) once there are :data:`MIN_MIXED` participants. ``study.json`` holds
only what the seeds determine (two runs of one protocol and seed give the same file);
response times and cut sessions go to ``study_extra.json``. docs/study.md lists every key.
"""
from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ccrl_ros import protocol
from ccrl_ros.analysis.sweeps import measures as paper_measures
from ccrl_ros.analysis.advisor.advisor_fit import Answer, SkillEstimate, estimate_skill
from ccrl_ros.analysis.runs.advisor_session import Call, human_side
from ccrl_ros.analysis.runs.bag_report import analyze_bag
from ccrl_ros.analysis.study.study_result import StudyAnalysis, StudySession
from ccrl_ros.analysis.study.study_data import DONE, PROTOCOL_COPY, read_state, session_bag
from ccrl_ros.core.world import optimal_q
from ccrl_ros.errors import BagError
from ccrl_ros.yaml_input import read_yaml_mapping

MIN_MIXED = 3
"""Participants a mixed model needs (a random effect estimated from fewer is no estimate)."""
MEASURES = ('sp', 'hs', 'ar', 'score')
SCORE_NOTE = ("conditions[].score is the mean over participants of each participant's eq. 8 "
              'score (normalised over their own sessions; what the Friedman test compares); '
              'conditions[].score_of_means is eq. 8 over the condition means')
"""What ``conditions[].score`` of study.json is (written into it)."""
MIXED_MEASURES = ('hs', 'ar')
"""The continuous measures of the mixed model (SP is 0 or 100 per session: Friedman only)."""


def clean(value: Any) -> Any:
    """JSON-safe: NaN and infinities as None, numpy numbers as Python numbers."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def bag_study_fields(run: Any) -> dict[str, Any] | None:
    """The study fields of a recorded run's session_config (None if it has none)."""
    from ccrl_ros.bag.reader import iter_messages
    topic = f'{run.namespace}/{protocol.SESSION_CONFIG}'
    for _t, _stamp, msg in iter_messages(run.path, [topic]):
        return protocol.session_config_study(str(msg.data))
    return None


def interval(est: Any) -> dict[str, Any] | None:
    if est is None:
        return None
    return {'value': est.value, 'low': est.low, 'high': est.high,
            'one_sided': est.at_bound or ''}


def skill_doc(est: SkillEstimate | None) -> dict[str, Any]:
    """tau, the best model with its parameters, the drift test, the answers counted."""
    if est is None or not est.n:
        return {'tau': None, 'best_model': None, 'best_params': {}, 'drift_p': None,
                'answers': est.n if est is not None else 0, 'optimal_share': None,
                'models': {}}
    best = est.fits[est.best]
    return {'tau': interval(est.tau), 'best_model': est.best,
            'best_params': {k: interval(v) for k, v in best.params.items()},
            'drift_p': est.drift_p, 'answers': est.n, 'optimal_share': est.share_optimal,
            'models': {m: {'aic': f.aic, 'akaike_weight': f.weight,
                           'params': {k: interval(v) for k, v in f.params.items()}}
                       for m, f in est.fits.items()}}


def pooled_estimate(sessions: Sequence[StudySession]) -> tuple[SkillEstimate | None, list[Call]]:
    """One participant's answers over all their sessions, episodes numbered on in the order
    the sessions ran (the degrading model's time axis spans the study)."""
    answers, calls, offset = [], [], 0
    first = sessions[0].analysis.run
    for s in sorted(sessions, key=lambda s: s.entry['position']):
        for c in s.calls:
            answers.append(Answer(state=c.state, move=c.move, episode=offset + c.episode,
                                  in_view=c.in_view, outcome=c.outcome))
            calls.append(c)
        offset += s.analysis.run.config.episodes
    if not answers:
        return None, calls
    trans = first.transitions()
    gamma = first.config.advisor.gamma
    return estimate_skill(trans, gamma, answers, n_episodes=offset,
                          q_star=optimal_q(trans, gamma)), calls


def _scores(cells: list[dict[str, Any]], w1: float) -> None:
    """Eq. 8 over ``cells`` (each with sp in %, hs, method): min and max over the collaborative
    ones; a method that never asks gets none."""
    collab = [c for c in cells if c['method'] in paper_measures.COLLABORATIVE]
    for c in cells:
        c['score'] = math.nan
    if not collab:
        return
    sp = np.array([c['sp'] for c in collab], dtype=float)
    hs = np.array([c['hs'] for c in collab], dtype=float)
    values = paper_measures.score(sp, hs, sp.min(), sp.max(), hs.min(), hs.max(), w1)
    for c, v in zip(collab, values):
        c['score'] = float(v)


def condition_tests(table: dict[str, dict[int, dict[str, Any]]], numbers: list[int]
                    ) -> list[dict[str, Any]]:
    """Friedman (or Wilcoxon for two conditions) per measure, participants as blocks, and
    the mixed model where there are enough participants (module docstring)."""
    from scipy import stats
    blocks = [p for p, row in table.items() if all(n in row for n in numbers)]
    k = len(numbers)
    out: list[dict[str, Any]] = []
    for m in MEASURES:
        test = 'friedman' if k >= 3 else 'wilcoxon'
        rec: dict[str, Any] = {'test': test, 'measure': m, 'blocks': len(blocks),
                               'conditions': k, 'statistic': None, 'p': None, 'note': ''}
        data = np.array([[table[p][n][m] for n in numbers] for p in blocks], dtype=float)
        if k < 2 or len(blocks) < 2:
            rec['note'] = (f'{len(blocks)} participant(s) with every condition and {k} '
                           'condition(s): too few for a test')
        elif np.isnan(data).any():
            rec['note'] = f'{m} undefined in some session (a method that never asks)'
        elif np.all(data == data[:, :1]):
            rec['note'] = f'{m} equal in every condition for every participant: nothing to test'
        else:
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')
                if k >= 3:
                    res = stats.friedmanchisquare(*data.T)
                else:
                    res = stats.wilcoxon(data[:, 0], data[:, 1])
            rec['statistic'], rec['p'] = float(res.statistic), float(res.pvalue)
        out.append(rec)
    for m in MIXED_MEASURES:
        out.append(mixed_model(table, numbers, m))
    return out


def mixed_model(table: dict[str, dict[int, dict[str, Any]]], numbers: list[int], measure: str
                ) -> dict[str, Any]:
    """``measure ~ condition + (1 | participant)`` by maximum likelihood, and the
    likelihood-ratio test of the condition (chi2 with k - 1 degrees of freedom)."""
    from scipy import stats
    rec: dict[str, Any] = {'test': 'mixed_model', 'measure': measure,
                           'participants': len(table), 'conditions': len(numbers),
                           'statistic': None, 'p': None, 'effects': {}, 'converged': None,
                           'note': ''}
    # A participant with fewer than 2 sessions tells nothing about the condition within a
    # participant: left out, not a reason to skip the model for everyone.
    kept = [p for p in table if sum(n in table[p] for n in numbers) >= 2]
    rows = [(p, n, table[p][n][measure]) for p in kept for n in numbers if n in table[p]]
    rec['participants'] = len(kept)
    if len(kept) < MIN_MIXED or len(numbers) < 2:
        rec['note'] = (f'{len(kept)} participant(s) with 2 sessions or more, {len(numbers)} '
                       f'condition(s): a mixed model needs at least {MIN_MIXED} participants '
                       'with 2 sessions each')
        return rec
    if len(kept) < len(table):
        rec['note'] = (f'left out (fewer than 2 sessions): '
                       f'{", ".join(p for p in table if p not in kept)}')
    y = np.array([r[2] for r in rows], dtype=float)
    if np.all(y == y[0]):
        rec['note'] = f'{measure} the same in every session: nothing to model'
        return rec
    import pandas as pd
    import statsmodels.formula.api as smf
    df = pd.DataFrame({'participant': [r[0] for r in rows], 'condition': [f'c{r[1]}' for r in
                                                                          rows], 'y': y})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            full = smf.mixedlm('y ~ C(condition)', df, groups=df['participant']).fit(
                reml=False)
            null = smf.mixedlm('y ~ 1', df, groups=df['participant']).fit(reml=False)
        except (ValueError, np.linalg.LinAlgError) as err:
            rec['note'] = f'no fit: {" ".join(str(err).split())[:120]}'
            return rec
    lr = max(0.0, 2.0 * (float(full.llf) - float(null.llf)))
    rec['statistic'], rec['df'] = lr, len(numbers) - 1
    rec['p'] = float(stats.chi2.sf(lr, len(numbers) - 1))
    rec['converged'] = bool(full.converged and null.converged)
    rec['effects'] = {name: float(v) for name, v in full.fe_params.items()}
    rec['group_variance'] = float(full.cov_re.iloc[0, 0])
    notes = [rec['note']] if rec['note'] else []
    notes += sorted({str(w.message).splitlines()[0][:100] for w in caught})
    if not rec['converged']:     # a likelihood ratio of fits that did not converge means nothing
        rec['p_unconverged'], rec['p'] = rec['p'], None
        notes.insert(0, 'the fit did not converge: no p (p_unconverged is its value)')
    rec['note'] = '; '.join(notes)
    return rec


def load_sessions(folder: str, out: Path, audit: bool) -> tuple[dict[str, Any],
                                                                list[StudySession], list[str]]:
    """The state and every finished session, analysed into ``out/sessions/...``."""
    state = read_state(folder)
    done, notes = [], []
    for entry in state['sessions']:
        if entry['status'] != DONE:
            notes.append(f'{entry["dir"]}: not run yet ({entry["status"]}): left out')
            continue
        bag = session_bag(folder, entry)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            a = analyze_bag(bag, out / entry['dir'], plots=False, audit=audit)
        notes += a.run.warnings
        fields = bag_study_fields(a.run)
        want = {'participant': entry['participant'], 'condition': entry['condition'],
                'position': entry['position'], 'name': state['study']}
        if fields is None or any(fields.get(k) != v for k, v in want.items()):
            notes.append(f'{entry["dir"]}: its bag names {fields} as its place in the study, '
                         f'not {want}')
        done.append(StudySession(entry=entry, analysis=a, study=fields))
    return state, done, notes


def analyze_study(folder: str, out_dir: str | None = None, w1: float = 0.5,
                  audit: bool = True, plots: bool = True) -> StudyAnalysis:
    """Analyse the study in ``folder`` into ``out_dir`` (default ``folder/analysis``)."""
    w1 = paper_measures.check_weight(w1)
    read_state(folder)     # a study folder, before anything is written
    out = Path(out_dir) if out_dir else Path(folder) / 'analysis'
    out.mkdir(parents=True, exist_ok=True)
    proto = read_yaml_mapping(os.path.join(folder, PROTOCOL_COPY), 'study protocol')
    state, sessions, notes = load_sessions(folder, out, audit)
    if not sessions:
        raise BagError(f'{folder}: no finished session to analyse')
    result = StudyAnalysis(name=state['study'], protocol=proto, sessions=sessions,
                           warnings=notes)
    build(result, state, w1)
    (out / 'study.json').write_text(json.dumps(clean(result.doc), indent=1) + '\n')
    (out / 'study_extra.json').write_text(json.dumps(clean(result.extra), indent=1) + '\n')
    if plots:
        from ccrl_ros.analysis.study.study_plots import write_plots
        result.plots = write_plots(result, str(out))
    from ccrl_ros.analysis.study.study_html import render
    (out / 'report.html').write_text(render(result), encoding='utf-8')
    return result


def build(result: StudyAnalysis, state: dict[str, Any], w1: float) -> None:
    """``result.doc`` (study.json) and ``result.extra`` (study_extra.json)."""
    conditions = result.protocol.get('conditions') or []
    participants = []
    for item in result.protocol.get('participants') or []:
        participants.append(item if isinstance(item, dict) else {'id': item})
    by_pid: dict[str, list[StudySession]] = {}
    for s in result.sessions:
        by_pid.setdefault(s.entry['participant'], []).append(s)
    people, extra_people = [], []
    table: dict[str, dict[int, dict[str, Any]]] = {}
    for p in participants:
        mine = sorted(by_pid.get(p['id'], []), key=lambda s: s.entry['position'])
        if not mine:
            continue
        est, calls = pooled_estimate(mine)
        cells = []
        session_docs = []
        for s in mine:
            m = s.analysis.measures
            cell = {'condition': s.entry['condition'], 'method': s.entry['method'],
                    'sp': 100.0 * float(m['sp']), 'hs': float(m['hs']), 'ar': float(m['ar'])}
            cells.append(cell)
            session_docs.append(dict(
                {k: s.entry[k] for k in ('condition', 'method', 'position', 'of', 'seed', 'dir')},
                sp=bool(m['sp']), hs=m['hs'], ar=m['ar'], requests=m['requests'],
                episodes=m['episodes'], audit=m.get('audit', ''),
                steps=[r.steps for r in s.analysis.rows], skill=skill_doc(s.estimate)))
        _scores(cells, w1)
        for cell, doc in zip(cells, session_docs):
            doc['score'] = cell['score']
        table[p['id']] = {c['condition']: c for c in cells}
        sk = skill_doc(est)
        kind = 'simulated' if p.get('simulated') is not None else 'person'
        people.append({'id': p['id'], 'kind': kind,
                       'simulated': p.get('simulated'), 'tau': sk['tau'],
                       'best_model': sk['best_model'], 'best_params': sk['best_params'],
                       'drift_p': sk['drift_p'], 'answers': sk['answers'],
                       'optimal_share': sk['optimal_share'], 'models': sk['models'],
                       'sessions': session_docs})
        side = human_side(calls)
        extra_people.append({'id': p['id'], 'response': side.as_dict(),
                             'per_session': [{'position': s.entry['position'],
                                              'response': human_side(s.calls).as_dict()
                                              ['response_s']} for s in mine]})
    numbers = sorted({n for row in table.values() for n in row})
    cond_docs = []
    for n in numbers:
        given = dict(conditions[n - 1]) if n - 1 < len(conditions) else {}
        method = str(given.pop('method', ''))
        vals = [row[n] for row in table.values() if n in row]
        cond_docs.append({'number': n, 'method': method, 'params': given,
                          'sp': float(np.mean([v['sp'] for v in vals])),
                          'hs': float(np.mean([v['hs'] for v in vals])),
                          'ar': float(np.mean([v['ar'] for v in vals])),
                          'participants': len(vals),
                          'cells': [{'participant': pid, **{k: row[n][k] for k in MEASURES}}
                                    for pid, row in table.items() if n in row]})
    # score: the mean over participants of each one's eq. 8 cell score (what the Friedman
    # test compares); score_of_means: eq. 8 over the condition means, as the paper's tables.
    _scores(cond_docs, w1)
    for doc in cond_docs:
        doc['score_of_means'] = doc['score']
        blocks: list[dict[str, Any]] = doc['cells']  # type: ignore[assignment]
        cell_scores = [c['score'] for c in blocks if not math.isnan(c['score'])]
        doc['score'] = float(np.mean(cell_scores)) if cell_scores else math.nan
    result.doc = {'study': result.name, 'order': result.protocol.get('order', 'latin'),
                  'w1': w1, 'score': SCORE_NOTE, 'participants': people, 'conditions': cond_docs,
                  'tests': condition_tests(table, numbers)}
    result.extra = {'study': result.name, 'participants': extra_people,
                    'cut_sessions': [c for e in state['sessions'] for c in e.get('cut', [])],
                    'bags': {s.entry['dir']: str(s.analysis.run.path) for s in result.sessions},
                    'warnings': result.warnings}
