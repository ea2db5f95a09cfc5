"""``ccrl study`` without ROS: the protocol's schema and its one-line refusals (nothing is
started), the counterbalanced orders, the sessions' seeds and system files, the study fields
of session_config, the pause's hook and the analysis' tests on hand-made tables."""
from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import threading

import pytest
import yaml

from conftest import REPO, wait_until

from ccrl_ros import protocol
from ccrl_ros.config import SessionConfig
from ccrl_ros.errors import ConfigError
from ccrl_ros.studies import study, study_protocol
from ccrl_ros.studies.study_protocol import check_protocol, orders, plan, williams_square

GOOD = {
    'study': {'name': 'pilot', 'seed': 1, 'person': 'teleop'},
    'session': {'world': 'I', 'view': 'full', 'episodes': 60},
    'conditions': [{'method': 'ccrl', 'lam': 0.9, 'omega': 3}, {'method': 'ia', 'psi': 0.7},
                   {'method': 'combined', 'lam': 0.3, 'omega': 1, 'psi': 1}],
    'order': 'latin',
    'participants': ['p01', {'id': 'p02'},
                     {'id': 'sim-a', 'simulated': {'model': 'reliable', 'rho': 0.9}}],
}


def with_(**changes):
    doc = yaml.safe_load(yaml.safe_dump(GOOD))
    doc.update(changes)
    return doc


def test_the_issue_protocol_reads_as_written():
    proto = check_protocol(GOOD, 'p.yaml')
    assert [c.method.method for c in proto.conditions] == ['ccrl', 'ia', 'combined']
    assert [p.kind for p in proto.participants] == ['person', 'person', 'simulated']
    cfg = proto.config(proto.participants[2], proto.conditions[1])
    assert isinstance(cfg, SessionConfig)
    assert (cfg.advisor.model, cfg.advisor.rho, cfg.advisor.view) == ('reliable', 0.9, 'full')
    assert cfg.method.psi == 0.7 and cfg.episodes == 60
    assert cfg.learner.beta == 1.3          # the paper's decay of world I, as ccrl launch
    # Every session has a seed of its own, whatever its place in the order.
    seeds = {proto.seed(p, c) for p in proto.participants for c in proto.conditions}
    assert len(seeds) == 9
    assert proto.config(proto.participants[0], proto.conditions[0]).advisor.model == 'softmax'


@pytest.mark.parametrize('doc, field, words', [
    (with_(conditions=[{'method': 'ccrl', 'lamda': 0.9}]), 'conditions[0].lamda',
     'unknown key'),
    (with_(conditions=[]), 'conditions', 'at least one condition'),
    (with_(conditions=[{'lam': 0.9}]), 'conditions[0].method', 'missing'),
    (with_(conditions=[{'method': 'ccrl', 'lam': 7}]), 'conditions[0].lam', '(0, 1]'),
    (with_(participants=['p01', {'id': 'p01'}]), 'participants[1].id', 'again'),
    (with_(participants=['../etc']), 'participants[0].id', 'safe file name'),
    (with_(participants=['a b']), 'participants[0].id', 'safe file name'),
    (with_(participants=[{'id': '.hidden'}]), 'participants[0].id', 'safe file name'),
    (with_(participants=[]), 'participants', 'at least one'),
    (with_(participants=[{'id': 's', 'simulated': {'model': 'oracle'}}]),
     'participants[0].simulated.model', 'allowed'),
    (with_(participants=[{'id': 's', 'age': 3}]), 'participants[0].age', 'unknown key'),
    (with_(study={'name': 'a/b'}), 'study.name', 'safe file name'),
    (with_(study={'seed': 1}), 'study.name', 'missing'),
    (with_(study={'name': 'x', 'person': 'robot'}), 'study.person', 'station, teleop'),
    (with_(order='alphabetical'), 'order', 'latin, random, as_listed'),
    (with_(extra=1), 'extra', 'unknown key'),
    (with_(session={'world': 'I', 'seed': 3}), 'session.seed', 'set by the study'),
    (with_(session={'world': 'I', 'method': {'method': 'ia'}}), 'session.method',
     'set by the study'),
    (with_(session={'world': 'nowhere'}), 'session.world', 'unknown world'),
    (with_(system={'seeds': 3}), 'system.seeds', 'not set by a protocol'),
    (with_(conditions=[{'method': 'importance'}]), 'conditions[0].method', 'a person'),
])
def test_a_bad_protocol_is_refused_in_one_line_naming_the_field(doc, field, words):
    with pytest.raises(ConfigError) as err:
        check_protocol(doc, 'p.yaml')
    text = str(err.value)
    assert '\n' not in text and text.startswith(f'p.yaml: {field}: '), text
    assert words in text, text


@pytest.mark.parametrize('bad', [
    with_(conditions=[{'method': 'ccrl', 'lamda': 0.9}]), with_(participants=['p', 'p']),
    with_(conditions=[]), with_(participants=['no/slash'])])
def test_ccrl_study_with_a_bad_protocol_starts_nothing(tmp_path, bad):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(bad))
    out = tmp_path / 'study'
    done = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'study', str(path), '--out',
                           str(out)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('ccrl study: error: '), done.stderr
    assert not out.exists()           # no folder, no session, no process


def test_a_session_ccrl_launch_would_refuse_is_refused_before_anything_starts(tmp_path):
    # The system section reaches ccrl launch --check: a node it does not know.
    doc = with_(system={'nodes': {'planner': {'x': 1}}})
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError) as err:
        study.new_study(str(path), str(tmp_path / 'study'), None)
    assert 'nodes.planner: unknown node' in str(err.value)
    assert 'ccrl_study_check' not in str(err.value)     # no temporary file named
    assert not (tmp_path / 'study').exists()


@pytest.mark.parametrize('n', range(1, 8))
def test_the_latin_orders_form_a_balanced_latin_square(n):
    rows = williams_square(n)
    assert len(rows) == (n if n % 2 == 0 or n == 1 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))                  # each row a permutation
    for block in (rows[:n], rows[n:]):
        if block:                                             # each a Latin square
            for col in range(n):
                assert sorted(r[col] for r in block) == list(range(n))
    pairs: dict[tuple[int, int], int] = {}
    for row in rows:
        for a, b in zip(row, row[1:]):
            pairs[(a, b)] = pairs.get((a, b), 0) + 1
    if n > 1:   # every ordered pair of different conditions follows each other equally often
        assert set(pairs) == set(itertools.permutations(range(n), 2))
        assert len(set(pairs.values())) == 1


def test_the_participants_orders_latin_random_and_as_listed():
    doc = with_(participants=[f'p{i}' for i in range(6)])
    latin = orders(check_protocol(doc))
    assert [latin[f'p{i}'] for i in range(3)] == [[c + 1 for c in r]
                                                  for r in williams_square(3)[:3]]
    for col in range(3):   # the first three participants: every condition once per place
        assert sorted(latin[f'p{i}'][col] for i in range(3)) == [1, 2, 3]
    rnd = orders(check_protocol(with_(order='random', participants=doc['participants'])))
    assert all(sorted(o) == [1, 2, 3] for o in rnd.values())
    assert rnd == orders(check_protocol(with_(order='random',
                                              participants=doc['participants'])))
    other = with_(order='random', participants=doc['participants'],
                  study={'name': 'pilot', 'seed': 2})
    assert rnd != orders(check_protocol(other))                  # the seed decides
    listed = orders(check_protocol(with_(order='as_listed')))
    assert set(map(tuple, listed.values())) == {(1, 2, 3)}
    slots = plan(check_protocol(GOOD))
    assert [s.folder for s in slots[:3]] == ['sessions/p01/1-ccrl', 'sessions/p01/2-ia',
                                             'sessions/p01/3-combined']
    assert [(s.participant.id, s.position) for s in slots[3:6]] == [('p02', 1), ('p02', 2),
                                                                    ('p02', 3)]


def test_every_session_system_file_carries_its_place_in_the_study():
    proto = check_protocol(GOOD)
    slots = plan(proto)
    person, sim = slots[4], slots[6]
    doc = study.system_mapping(proto, person, '/tmp/x')
    assert doc['advisor'] == 'teleop' and doc['seeds'] == 1 and doc['out_dir'] == '/tmp/x'
    fields = protocol.decode_study(doc['nodes']['learner']['study'])
    assert fields == {'name': 'pilot', 'participant': 'p02',
                      'condition': person.condition.number,
                      'method': person.condition.method.method, 'position': 2, 'of': 3}
    assert study.system_mapping(proto, sim, '/tmp/x')['advisor'] == 'simulated'
    assert doc['session']['seed'] == proto.seed(person.participant, person.condition)


def test_the_study_fields_round_trip_through_session_config():
    cfg = SessionConfig()
    fields = {'name': 'pilot', 'participant': 'p02', 'condition': 3, 'method': 'combined',
              'position': 1, 'of': 3}
    text = protocol.encode_session_config(cfg, fields)
    assert protocol.decode_session_config(text) == cfg
    assert protocol.session_config_study(text) == fields
    assert protocol.session_config_study(protocol.encode_session_config(cfg)) is None
    assert protocol.decode_study(protocol.encode_study(fields)) == fields
    assert protocol.decode_study('') is None
    for bad, words in (({**fields, 'participant': '../x'}, 'study.participant'),
                       ({**fields, 'position': 4}, 'study.position'),
                       ({**fields, 'age': 3}, 'study.age: unknown key'),
                       ({k: v for k, v in fields.items() if k != 'of'}, 'study.of')):
        with pytest.raises(ValueError, match=words.replace('.', r'\.')):
            protocol.check_study(bad)


def test_the_pause_ends_with_the_go_file(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, 'stdin', open(os.devnull))     # no terminal: the file only
    slot = plan(check_protocol(GOOD))[0]
    done = threading.Event()
    t = threading.Thread(target=lambda: (study.wait_for_go(slot, str(tmp_path)), done.set()))
    t.start()
    assert not done.wait(0.5)                              # waits for the experimenter
    (tmp_path / 'go').write_text('')
    assert done.wait(10)
    t.join()
    assert not (tmp_path / 'go').exists()                  # consumed: the next pause waits


def test_the_pause_ends_with_enter(tmp_path, monkeypatch):
    r, w = os.pipe()
    monkeypatch.setattr(sys, 'stdin', os.fdopen(r))
    slot = plan(check_protocol(GOOD))[0]
    done = threading.Event()
    t = threading.Thread(target=lambda: (study.wait_for_go(slot, str(tmp_path)), done.set()))
    t.start()
    assert not done.wait(0.5)
    os.write(w, b'\n')
    assert done.wait(10)
    t.join()
    os.close(w)


def test_condition_tests_find_a_condition_that_matters_and_none_that_does_not():
    from ccrl_ros.analysis.study.study_report import condition_tests
    rng = __import__('numpy').random.default_rng(3)

    def table(effect: float) -> dict:
        out = {}
        for p in range(8):
            base = rng.normal(100, 30)
            out[f'p{p}'] = {n: {'sp': 100.0 * (n > 1), 'hs': base + effect * n +
                                rng.normal(0, 5), 'ar': 10.0, 'score': 0.5} for n in (1, 2, 3)}
        return out
    strong = {(t['test'], t['measure']): t for t in condition_tests(table(40.0), [1, 2, 3])}
    assert strong[('friedman', 'hs')]['p'] < 0.01
    assert strong[('mixed_model', 'hs')]['p'] < 0.01
    assert strong[('friedman', 'ar')]['p'] is None and 'equal' in strong[('friedman', 'ar')][
        'note']
    null = {(t['test'], t['measure']): t for t in condition_tests(table(0.0), [1, 2, 3])}
    assert null[('mixed_model', 'hs')]['p'] > 0.01
    few = condition_tests({'p0': table(1.0)['p0']}, [1, 2, 3])
    assert all(t['p'] is None for t in few)


def test_the_mixed_model_drops_a_one_session_participant_and_gives_no_p_unconverged(
        monkeypatch):
    # Review 8a: one participant with a single session skipped the model for everyone;
    # 8c: a fit that did not converge still reported its p.
    from ccrl_ros.analysis.study.study_report import mixed_model
    rng = __import__('numpy').random.default_rng(4)
    table = {}
    for p in range(6):
        base = rng.normal(100, 30)
        table[f'p{p}'] = {n: {'hs': base + 40.0 * n + rng.normal(0, 5)} for n in (1, 2, 3)}
    table['late'] = {1: {'hs': 90.0}}
    rec = mixed_model(table, [1, 2, 3], 'hs')
    assert rec['p'] is not None and rec['p'] < 0.01 and rec['participants'] == 6
    assert 'left out (fewer than 2 sessions): late' in rec['note']
    import statsmodels.regression.mixed_linear_model as mlm
    fit = mlm.MixedLM.fit

    def unconverged(self, *args, **kwargs):
        result = fit(self, *args, **kwargs)
        result.converged = False
        return result
    monkeypatch.setattr(mlm.MixedLM, 'fit', unconverged)
    rec = mixed_model(table, [1, 2, 3], 'hs')
    assert rec['p'] is None and rec['converged'] is False and rec['p_unconverged'] < 0.01
    assert rec['note'].startswith('the fit did not converge: no p')


def test_the_study_verb_is_listed(capsys):
    from ccrl_ros import cli
    assert cli.main(['study']) == 2
    assert 'protocol file and --out' in capsys.readouterr().err
    assert study_protocol.ORDERS == ('latin', 'random', 'as_listed')


def test_ccrl_launch_check_starts_nothing_and_says_ok_or_the_one_line(tmp_path):
    ok = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'launch',
                         os.path.join(REPO, 'config', 'system.yaml'), '--check'], cwd=tmp_path,
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and ': ok (1 session(s) of ccrl' in ok.stdout, ok.stderr
    bad = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', 'launch',
                          os.path.join(REPO, 'config', 'system.yaml'), '--check', '--world',
                          'nowhere'], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count('\n') == 1, bad.stderr
    assert 'world' in bad.stderr and os.listdir(tmp_path) == []    # no ccrl_runs, no bag


def test_resume_refuses_a_study_another_ccrl_study_still_runs(tmp_path):
    doc = with_(conditions=[{'method': 'ia'}],
                participants=[{'id': 's', 'simulated': {'tau': 0.1}}])
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(doc))
    folder = tmp_path / 'study'
    proto = study.new_study(str(path), str(folder), None)
    assert study.resumed_study(str(folder)).info == proto.info
    # Another ccrl study holds the folder (a lock, not a pid mark: two resumes that both read
    # the state before either writes it cannot both pass).
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import sys\nfrom ccrl_ros.studies import study\n'
         'from ccrl_ros.folder_lock import folder_lock\n'
         f'with folder_lock({str(folder)!r}, "resume", "busy"):\n'
         '    print("locked", flush=True)\n    sys.stdin.read()\n'],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert holder.stdout is not None
    before = (folder / 'study_state.json').read_text()
    try:
        assert holder.stdout.readline() == 'locked\n'
        with pytest.raises(ConfigError, match='is being run by another ccrl study'):
            study.StudyRun(str(folder), proto).run()
        assert (folder / 'study_state.json').read_text() == before      # nothing touched
    finally:
        holder.communicate('', timeout=60)
    assert holder.returncode == 0
    (folder / 'protocol.yaml').write_text(yaml.safe_dump(with_()))   # edited since
    with pytest.raises(ConfigError, match='does not list the sessions'):
        study.resumed_study(str(folder))


def test_ccrl_analyze_of_bags_still_needs_out_and_of_a_study_folder_its_state(tmp_path,
                                                                              capsys):
    from ccrl_ros import cli
    assert cli.main(['analyze', str(tmp_path / 'some_bag')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'out: required for bags' in err
    (tmp_path / 'study_state.json').write_text('{"version": 99}')
    assert cli.main(['analyze', str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'not a study state of version 1' in err


def test_the_stations_address_is_found_in_the_launch_output_or_the_node_logs(tmp_path,
                                                                            capsys):
    doc = with_(conditions=[{'method': 'ia'}], participants=['p01'],
                study={'name': 'pilot', 'person': 'teleop'})
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(doc))
    folder = tmp_path / 'study'
    proto = study.new_study(str(path), str(folder), None)
    run = study.StudyRun(str(folder), proto)
    (slot,) = run.slots
    logs = folder / slot.folder / 'I_ia_seed1001_x' / 'logs'
    logs.mkdir(parents=True)
    (logs / 'station.log').write_text('[INFO] [ccrl.station]: ready\n[INFO] [ccrl.station]: '
                                      'station advisor: http://127.0.0.1:8765/\n')
    run.scan_logs(str(folder / slot.folder), slot)
    assert run.url == 'http://127.0.0.1:8765/'
    assert 'p01 advises at http://127.0.0.1:8765/ (session 1 of 1' in capsys.readouterr().out
    assert json.loads((folder / 'status.json').read_text())['url'] == run.url
    run.url = ''
    run.note_url('  [station-1] station advisor: http://[::1]:9000/ more', slot)
    assert run.url == 'http://[::1]:9000/'
    # A station the launch restarted (port 0) serves at a new address: the latest line wins.
    capsys.readouterr()
    run.note_url('station advisor: http://127.0.0.1:9001/', slot)
    assert run.url == 'http://127.0.0.1:9001/'
    assert json.loads((folder / 'status.json').read_text())['url'] == run.url
    assert 'p01 advises at http://127.0.0.1:9001/' in capsys.readouterr().out
    run.note_url('station advisor: http://127.0.0.1:9001/', slot)   # the same: said once
    assert capsys.readouterr().out == ''
    run.url = ''
    run.note_url('station advisor ready, no address yet', slot)
    assert run.url == ''


def begun_study(tmp_path):
    """A one-session study whose session folder exists (the study was killed in it)."""
    doc = with_(conditions=[{'method': 'ia'}],
                participants=[{'id': 's', 'simulated': {'tau': 0.1}}])
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(doc))
    folder = tmp_path / 'study'
    proto = study.new_study(str(path), str(folder), None)
    (slot,) = plan(proto)
    where = folder / slot.folder
    where.mkdir(parents=True)
    (where / study.SYSTEM_FILE).write_text('{}\n')
    return folder, proto, where


def old_launch(system_file):
    """A process with the command line of the killed study's launch; ends when stdin closes.
    Returned once /proc shows its command line (empty for a moment after the exec)."""
    proc = subprocess.Popen([sys.executable, '-c', 'import sys; sys.stdin.read()',
                             'ccrl_ros.cli', 'launch', str(system_file)],
                            stdin=subprocess.PIPE, text=True)
    wait_until(lambda: proc.pid in study.launches_of(str(system_file)), 60,
               f'pid {proc.pid} among the launches of {system_file}', every=0.01,
               give_up=lambda: proc.poll() is not None,
               seen=lambda: study.launches_of(str(system_file)))
    return proc


def test_resume_never_overlaps_the_killed_studys_launch_still_running(tmp_path, monkeypatch):
    # Killed between starting the launch and saving RUNNING: no launch_pid in the state; the
    # launch is found by its command line, and a resume that cannot outwait it is refused.
    folder, proto, where = begun_study(tmp_path)
    started = []
    monkeypatch.setattr(study.StudyRun, 'session', lambda self, slot, entry: started.append(1))
    monkeypatch.setattr(study, 'STALE_WAIT', 0.5)
    launch = old_launch(where / study.SYSTEM_FILE)
    try:
        with pytest.raises(ConfigError, match=f'the launch of the killed study \\(pid '
                           f'{launch.pid}\\) still runs'):
            study.StudyRun(str(folder), proto, say=lambda _t: None).run()
    finally:
        launch.communicate('', timeout=60)
    assert started == [] and sorted(os.listdir(where.parent)) == [where.name]   # no rename


def test_resume_waits_for_the_old_launch_and_never_repeats_a_finished_session(tmp_path,
                                                                             monkeypatch):
    # Killed after the launch wrote results.json and closed its bag, before DONE was saved.
    folder, proto, where = begun_study(tmp_path)
    (where / 'I_ia_seed1_x' / 'bag').mkdir(parents=True)
    (where / 'I_ia_seed1_x' / 'results.json').write_text('{}')
    (where / 'I_ia_seed1_x' / 'bag' / 'metadata.yaml').write_text('{}')
    started = []
    monkeypatch.setattr(study.StudyRun, 'session', lambda self, slot, entry: started.append(1))
    launch = old_launch(where / study.SYSTEM_FILE)
    said = []

    def say(text):
        said.append(text)
        if text.startswith('waiting') and launch.stdin:
            launch.stdin.close()        # the old launch ends while the study waits for it
    try:
        assert study.StudyRun(str(folder), proto, say=say).run() == 0
    finally:
        launch.kill()
        launch.wait(timeout=60)
    assert said[0] == f'waiting (up to 60 s) for the launch of the killed study (pid ' \
        f'{launch.pid}) to stop'
    assert started == [] and sorted(os.listdir(where.parent)) == [where.name]
    (entry,) = json.loads((folder / 'study_state.json').read_text())['sessions']
    assert (entry['status'], entry['launch_dir'], entry['cut']) == ('done', 'I_ia_seed1_x', [])
    # A bag left open (no metadata.yaml) is no finished session: cut, kept, run again.
    (entry,) = (state := json.loads((folder / 'study_state.json').read_text()))['sessions']
    entry['status'] = 'running'
    (folder / 'study_state.json').write_text(json.dumps(state))
    (where / 'I_ia_seed1_x' / 'bag' / 'metadata.yaml').unlink()
    assert study.StudyRun(str(folder), proto, say=lambda _t: None).run() == 0
    assert started == [1] and (where.parent / f'{where.name}.cut-1').is_dir()


def test_an_empty_simulated_block_is_a_stand_in_with_the_advisors_defaults_not_a_person():
    from ccrl_ros.analysis.study.study_html import _truth
    proto = check_protocol(with_(participants=['p01', {'id': 'sim', 'simulated': {}}]),
                           'p.yaml')
    assert [p.kind for p in proto.participants] == ['person', 'simulated']
    cfg = proto.config(proto.participants[1], proto.conditions[0])
    assert cfg.advisor.model == 'softmax'
    assert _truth({}) == 'simulated, advisor defaults' and _truth(None) == 'a person'
