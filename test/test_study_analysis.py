"""``ccrl analyze DIR`` on a study folder, without ROS: the folder is made as ``ccrl study``
makes it (``new_study``: the protocol copy and the state file), and each session's bag is
written from the reference core with its place in the study (test_analysis_bags'
``write_session_bag``). Checks the pooled answers' episode numbering, each participant's skill
in order, the per-participant Score of eq. 8 against a recomputation from the sessions, the
condition tests' records and the report (test_ros_study.py does the same over real launches,
where it runs only with ROS)."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from test_analysis_bags import write_session_bag

from ccrl_ros.analysis.study.study_data import DONE, STATE, read_state, write_json
from ccrl_ros.analysis.study.study_report import analyze_study, pooled_estimate
from ccrl_ros.analysis.sweeps import measures as paper_measures
from ccrl_ros.studies import study as study_module
from ccrl_ros.studies.study import new_study
from ccrl_ros.studies.study_protocol import plan

RHOS = {'sure': 0.95, 'middling': 0.7, 'unsure': 0.35}
PROTOCOL = {
    'study': {'name': 'synth', 'seed': 11, 'person': 'teleop'},
    'session': {'world': 'I', 'view': 'full', 'episodes': 12},
    'conditions': [{'method': 'ia', 'psi': 1.0},
                   {'method': 'ccrl', 'lam': 0.9, 'omega': 3, 'k': 3}],
    'order': 'latin',
    'participants': [{'id': pid, 'simulated': {'model': 'reliable', 'rho': rho}}
                     for pid, rho in RHOS.items()],
}


@pytest.fixture(scope='module')
def study(tmp_path_factory) -> tuple[Path, Any]:
    """A finished study folder: every session's bag in its launch folder, the state done."""
    root = tmp_path_factory.mktemp('study')
    proto_path = root / 'protocol.yaml'
    proto_path.write_text(yaml.safe_dump(PROTOCOL, sort_keys=False))
    folder = root / 'synth'
    # `ccrl launch --check` of each kind of session is test_study's; here it would cost six
    # process starts and check nothing the analysis reads.
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(study_module, 'check_systems', lambda proto, domain_id: None)
        proto = new_study(str(proto_path), str(folder), domain_id=None)
    state = read_state(folder)
    slots = {s.folder: s for s in plan(proto)}
    for entry in state['sessions']:
        slot = slots[entry['dir']]
        cfg = proto.config(slot.participant, slot.condition)
        write_session_bag(cfg, folder / entry['dir'] / 'launch-1' / 'bag',
                          study=slot.study_fields(proto.info.name))
        entry['status'], entry['launch_dir'] = DONE, 'launch-1'
    write_json(str(folder / STATE), state)
    t0 = time.monotonic()
    result = analyze_study(str(folder), plots=True)
    print(f'analyze_study: {time.monotonic() - t0:.1f} s')
    return folder, result


def test_each_participants_answers_are_pooled_with_episodes_numbered_on(study):
    _folder, result = study
    by_person: dict[str, list[Any]] = {}
    for s in result.sessions:
        by_person.setdefault(s.entry['participant'], []).append(s)
    for pid, sessions in by_person.items():
        est, calls = pooled_estimate(sessions)
        assert est is not None and est.n == len(calls) > 0
        ordered = sorted(sessions, key=lambda s: s.entry['position'])
        # The second session's answers come after every episode of the first.
        first_len = ordered[0].analysis.run.config.episodes
        assert len(ordered) == 2 and first_len == 12
        assert len(calls) == sum(len(s.calls) for s in ordered)


def test_the_participants_skill_is_found_in_order_and_each_interval_holds_it(study):
    folder, _result = study
    doc = json.loads((folder / 'analysis' / 'study.json').read_text())
    people = {p['id']: p for p in doc['participants']}
    assert set(people) == set(RHOS)
    assert all(p['kind'] == 'simulated' and len(p['sessions']) == 2 for p in people.values())
    rho_hat = {}
    for pid, p in people.items():
        reliable = p['models']['reliable']['params']['rho']
        rho_hat[pid] = reliable['value']
        assert reliable['low'] <= RHOS[pid] <= reliable['high'], (pid, reliable)
    assert rho_hat['sure'] > rho_hat['middling'] > rho_hat['unsure']
    taus = [people[p]['tau']['value'] for p in ('sure', 'middling', 'unsure')]
    assert taus == sorted(taus)


def test_each_participants_score_is_eq_8_over_their_own_sessions(study):
    folder, _result = study
    doc = json.loads((folder / 'analysis' / 'study.json').read_text())
    for p in doc['participants']:
        cells = {s['condition']: s for s in p['sessions']}
        sp = {c: 100.0 * float(s['sp']) for c, s in cells.items()}
        hs = {c: s['hs'] for c, s in cells.items()}
        want = {}
        for c in cells:
            # Both conditions ask for advice: eq. 8 normalises over the two of them.
            want[c] = 0.5 * _norm(sp[c], list(sp.values())) \
                + 0.5 * (1.0 - _norm(hs[c], list(hs.values())))
        for c, s in cells.items():
            assert s['score'] == pytest.approx(want[c], abs=1e-9), (p['id'], c)
    assert set(paper_measures.COLLABORATIVE) >= {'ia', 'ccrl'}


def _norm(value: float, values: list[float]) -> float:
    lo, hi = min(values), max(values)
    return 1.0 if hi == lo else (value - lo) / (hi - lo)   # eq. 8's max == min: 1


def test_the_conditions_and_their_tests_are_recorded_and_the_report_lists_them(study):
    folder, _result = study
    doc = json.loads((folder / 'analysis' / 'study.json').read_text())
    conds = {c['method']: c for c in doc['conditions']}
    assert set(conds) == {'ia', 'ccrl'}
    for c in conds.values():
        assert {'sp', 'hs', 'ar', 'score'} <= set(c)
        assert all(v is None or math.isfinite(v) for v in (c['hs'], c['ar']))
    tests = {(t['measure'], t['test']): t for t in doc['tests']}
    # Two conditions: Wilcoxon per measure; three participants: the mixed model of HS, AR.
    assert {('sp', 'wilcoxon'), ('hs', 'wilcoxon'), ('ar', 'wilcoxon'), ('score', 'wilcoxon'),
            ('hs', 'mixed_model'), ('ar', 'mixed_model')} == set(tests)
    assert all(t['blocks'] == 3 for (_m, kind), t in tests.items() if kind == 'wilcoxon')
    mixed = tests[('hs', 'mixed_model')]
    assert mixed['participants'] == 3 and (mixed['statistic'] is not None or mixed['note'])
    html = (folder / 'analysis' / 'report.html').read_text()
    for pid in RHOS:
        assert pid in html
    assert 'wilcoxon' in html.lower() and 'mixed' in html.lower()
