"""Synthetic bags of whole sessions, and what ccrl analyze / ccrl audit make of them.

``write_session_bag`` runs the reference session loop (the same core calls, in the same order,
as :func:`ccrl_ros.core.session.run_session`) and records every message the node system would
publish (msg_docs/), serialized with rosbags: no ROS needed, any method and view, in a
fraction of a second. ``copy_bag`` rewrites a bag with one message changed (tampering).
test_analysis_ros.py checks the same things on bags of the real node system.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd
import pytest
import yaml
from rosbags.typesys import Stores, get_typestore

from ccrl_ros.protocol import encode_session_config, kv_text
from ccrl_ros.analysis.runs.audit import audit
from ccrl_ros.analysis.runs.bag_report import analyze, read_episodes_csv
from ccrl_ros.bag.types import shipped_defs, types_from_msgdef
from ccrl_ros.bag.writer import BagWriter
from ccrl_ros.config import SessionConfig
from ccrl_ros.core.advisor import SimulatedAdvisor
from ccrl_ros.core.agent import GridSimulator, Learner
from ccrl_ros.core.selftests import MODE_GUIDED, MODE_NAMES, Supervisor
from ccrl_ros.core.session import SessionResult, run_session
from ccrl_ros.core.world import EVENT_GOAL, load_world, optimal_q
from ccrl_ros.engine.batch import run_batch

T0 = 1_700_000_000_000_000_000
NS = '/ccrl'
EVENT = 'rcl_interfaces/srv/SetParameters_Event'
STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'
DIAG = 'diagnostic_msgs/msg/DiagnosticArray'
TOPICS = {
    'session_config': 'std_msgs/msg/String', 'world': 'std_msgs/msg/String',
    'mode': STATUS, 'episode_summary': STATUS, 'action': 'std_msgs/msg/Int32MultiArray',
    'observation': 'std_msgs/msg/Float64MultiArray', 'request_advice/_service_event': EVENT,
}
OBS_LABEL = 'episode,step,x,y,z,reward,event,terminal,done'

_STORE = None


def store():
    """A typestore with the Jazzy messages and the shipped SetParameters event types."""
    global _STORE
    if _STORE is None:
        s = get_typestore(Stores.ROS2_JAZZY)
        _rihs, msgdef = shipped_defs()[EVENT]
        s.register({name: t for name, t in types_from_msgdef(EVENT, msgdef).items()
                    if name not in s.fielddefs})
        _STORE = s
    return _STORE


class Recorder:
    """Serializes messages into a BagWriter with increasing timestamps."""

    def __init__(self, path: Path, topics: dict[str, str] | None = None, ns: str = NS,
                 flush_each_episode: bool = True) -> None:
        self.s = store()
        self.writer = BagWriter(path, flush_period=None).open()
        self.conns = {t: self.writer.add_connection(f'{ns}/{t}', ty)
                      for t, ty in (topics or TOPICS).items()}
        self.types = dict(topics or TOPICS)
        self.diag = self.writer.add_connection('/diagnostics', DIAG)
        self.t = T0
        self.ns = ns
        self.flush_each_episode = flush_each_episode

    def put(self, topic: str, msg: Any) -> None:
        self.t += 1000
        if topic == '/diagnostics':
            conn, ty = self.diag, DIAG
        elif topic in self.conns:
            conn, ty = self.conns[topic], self.types[topic]
        else:
            return
        self.writer.write(conn, self.t, bytes(self.s.serialize_cdr(msg, ty)))

    # -- message builders ------------------------------------------------------------------

    def T(self, name: str):
        return self.s.types[name]

    def string(self, text: str):
        return self.T('std_msgs/msg/String')(data=text)

    def status(self, name: str, message: str, values: dict[str, Any], level: int = 0):
        kv = self.T('diagnostic_msgs/msg/KeyValue')
        return self.T(STATUS)(level=level, name=name, message=message, hardware_id=self.ns,
                              values=[kv(key=k, value=kv_text(v)) for k, v in values.items()])

    def array(self, kind: str, label: str, data: list, dtype) -> Any:
        dim = self.T('std_msgs/msg/MultiArrayDimension')(label=label, size=len(data),
                                                         stride=len(data))
        layout = self.T('std_msgs/msg/MultiArrayLayout')(dim=[dim], data_offset=0)
        return self.T(kind)(layout=layout, data=np.array(data, dtype=dtype))

    def event(self, kind: int, seq: int, request: dict[str, Any] | None,
              reply: tuple[bool, str] | None):
        T = self.T
        time_type = T('builtin_interfaces/msg/Time')
        stamp = time_type(sec=int(self.t // 10 ** 9), nanosec=int(self.t % 10 ** 9))
        gid = np.zeros(16, dtype=np.uint8)
        gid[0] = 1 if kind in (0, 3) else 2
        info_type = T('service_msgs/msg/ServiceEventInfo')
        info = info_type(event_type=kind, stamp=stamp, client_gid=gid, sequence_number=seq)
        reqs, resps = [], []
        if request is not None:
            params = []
            for name, value in request.items():
                is_str = isinstance(value, str)
                pv = T('rcl_interfaces/msg/ParameterValue')(
                    type=4 if is_str else 2, bool_value=False,
                    integer_value=0 if is_str else int(value), double_value=0.0,
                    string_value=value if is_str else '',
                    byte_array_value=np.array([], dtype=np.uint8),
                    bool_array_value=np.array([], dtype=bool),
                    integer_array_value=np.array([], dtype=np.int64),
                    double_array_value=np.array([], dtype=np.float64), string_array_value=[])
                params.append(T('rcl_interfaces/msg/Parameter')(name=name, value=pv))
            reqs = [T('rcl_interfaces/srv/SetParameters_Request')(parameters=params)]
        if reply is not None:
            res = T('rcl_interfaces/msg/SetParametersResult')(successful=reply[0],
                                                              reason=reply[1])
            resps = [T('rcl_interfaces/srv/SetParameters_Response')(results=[res])]
        return T(EVENT)(info=info, request=reqs, response=resps)

    def close(self) -> None:
        self.writer.close()


def decision_values(d, sup: Supervisor) -> dict[str, Any]:
    return {'episode': d.episode, 'mode': d.mode, 'mode_name': d.mode_name, 'ir': d.ir,
            't_c': d.t_c, 't_p': d.t_p, 'ml': d.ml, 'rejected_at': sup.rejected_at,
            'converged_at': sup.converged_at, 'episodes_done': len(sup.costs)}


def write_session_bag(cfg: SessionConfig, path: Path, events: bool = True,
                      study: dict[str, Any] | None = None) -> SessionResult:
    """Run ``cfg`` with the core and record it as the node system would (flushed after each
    episode, like the recorder); ``events=False`` leaves out the advice service events;
    ``study``: the session's place in a study, in its session_config as the learner writes it.
    Returns the reference result of the session."""
    world = load_world(cfg.world)
    trans = world.compile(cfg.env)
    q_star = optimal_q(trans, cfg.advisor.gamma)
    topics = dict(TOPICS)
    if not events:
        del topics['request_advice/_service_event']
    rec = Recorder(path, topics)
    rec.put('session_config', rec.string(encode_session_config(cfg, study)))
    doc = {'world': world.to_mapping(), 'env': cfg.env.to_mapping(), 'frame_id': 'grid',
           'state_index': '(x * size + y) * size + z'}
    rec.put('world', rec.string(yaml.safe_dump(doc, sort_keys=False)))
    advisor = SimulatedAdvisor.build(trans, cfg.advisor, cfg.seed, q_star=q_star)
    sup = Supervisor(cfg.method, trans.max_steps)
    learner = Learner(cfg, trans.reward.shape[0])
    sim = GridSimulator(trans)
    rid = 0
    d = sup.decide()
    rec.put('mode', rec.status('ccrl supervisor: mode', f'episode 1: {d.mode_name}',
                               decision_values(d, sup)))
    for n in range(1, cfg.episodes + 1):
        learner.begin_episode(n, d.mode == MODE_GUIDED)
        s = sim.reset(n)
        rec.put('action', rec.array('std_msgs/msg/Int32MultiArray', 'episode,step,move',
                                    [n, 0, -1], np.int32))
        x, y, z = world.cell(s)
        rec.put('observation', rec.array('std_msgs/msg/Float64MultiArray', OBS_LABEL,
                                         [n, 0, x, y, z, 0, 0, 0, 0], np.float64))
        reached = False
        while True:
            t = sim.step_count
            asked = learner.wants_advice(s)
            advice = None
            if asked:
                rid += 1
                advice = advisor.advise(s, n, t)
                cell = world.cell(s)
                req = {'episode': n, 'step': t, 'x': cell[0], 'y': cell[1], 'z': cell[2],
                       'requester': '/ccrl/learner', 'request_id': rid}
                reply = ((True, f'request_id={rid} action={advice}') if advice is not None
                         else (False, f'request_id={rid} no advice: outside the field of view'))
                for kind in range(4):
                    rec.put('request_advice/_service_event',
                            rec.event(kind, rid, req if kind < 2 else None,
                                      reply if kind >= 2 else None))
            a = learner.act(s, t, asked, advice)
            rec.put('action', rec.array('std_msgs/msg/Int32MultiArray', 'episode,step,move',
                                        [n, t, a], np.int32))
            out = sim.step(a)
            x, y, z = world.cell(out.state)
            rec.put('observation', rec.array(
                'std_msgs/msg/Float64MultiArray', OBS_LABEL,
                [n, out.step, x, y, z, out.reward, out.event, float(out.terminal),
                 float(out.done)], np.float64))
            learner.learn(s, a, out)
            reached = out.event == EVENT_GOAL
            if out.done:
                break
            s = out.state
        steps = sim.step_count
        rec.put('episode_summary', rec.status(
            'learner: episode', f'episode {n}: {steps} steps',
            {'episode': n, 'steps': steps, 'reached': reached, 'mode': d.mode,
             'helped': learner.helped, 'requests': learner.requests,
             'unavailable': learner.unavailable}))
        sup.record(steps, reached, learner.helped)
        if rec.flush_each_episode:
            rec.writer.flush()
        if n < cfg.episodes:
            d = sup.decide()
            rec.put('mode', rec.status('ccrl supervisor: mode', f'episode {n + 1}: '
                                       f'{MODE_NAMES[d.mode]}', decision_values(d, sup)))
    final = rec.status('ccrl supervisor: mode', f'session over after {cfg.episodes} episodes, '
                       f'ML={sup.ml}', {'rejected_at': sup.rejected_at,
                                        'converged_at': sup.converged_at,
                                        'episodes_done': len(sup.costs)})
    header = rec.T('std_msgs/msg/Header')(stamp=rec.T('builtin_interfaces/msg/Time')(
        sec=0, nanosec=0), frame_id='')
    rec.put('/diagnostics', rec.T('diagnostic_msgs/msg/DiagnosticArray')(header=header,
                                                                         status=[final]))
    rec.close()
    return run_session(cfg)


def copy_bag(src: Path, dst: Path, edit: Callable[[str, int, Any], Any | None],
             drop: Callable[[str], bool] = lambda topic: False) -> None:
    """Rewrite the bag ``src`` as ``dst``; ``edit(topic, index in topic, message)`` may return
    a changed message (else None: the raw bytes are copied); topics with ``drop(topic)`` are
    left out altogether."""
    from ccrl_ros.bag.reader import open_bag
    with open_bag(src) as bag:
        writer = BagWriter(dst, flush_period=None).open()
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype)
                 for c in bag.reader.connections if not drop(c.topic)}
        index: dict[str, int] = {}
        for conn, stamp, raw in bag.reader.messages():
            if conn.topic not in conns:
                continue
            i = index.get(conn.topic, 0)
            index[conn.topic] = i + 1
            msg = edit(conn.topic, i, bag.reader.deserialize(raw, conn.msgtype))
            if msg is not None:
                raw = bytes(bag.reader.typestore.serialize_cdr(msg, conn.msgtype))
            writer.write(conns[conn.topic], stamp, raw)
        writer.close()


def session(**kw: Any) -> SessionConfig:
    base: dict[str, Any] = {'world': 'I', 'episodes': 25, 'seed': 0, 'learner': {'beta': 1.3}}
    for key, value in kw.items():
        if isinstance(value, dict):
            base.setdefault(key, {}).update(value)
        else:
            base[key] = value
    return SessionConfig.from_mapping(base)


CASES = {
    'ccrl_random_rejects': session(seed=5, episodes=30, advisor={'tau': 1.0},
                                   method={'method': 'ccrl', 'k': 3}),
    'ccrl_limited': session(seed=2, advisor={'tau': 0.3, 'view': 'limited'},
                            method={'method': 'ccrl', 'k': 3}),
    'ia_expert': session(seed=1, episodes=15, advisor={'tau': 0.01},
                         method={'method': 'ia', 'psi': 1.0}),
    'combined_limited': session(seed=3, advisor={'tau': 0.01, 'view': 'limited'},
                                method={'method': 'combined', 'k': 3, 'psi': 1.0}),
    'autonomous': session(seed=4, episodes=20, method={'method': 'autonomous'}),
}


def engine_columns(cfg: SessionConfig) -> dict[str, Any]:
    b = run_batch([cfg], engine='numba')
    return {'steps': b.steps[0].tolist(), 'reached': b.reached[0].tolist(),
            'mode': b.mode[0].tolist(), 'helped': b.helped[0].tolist(),
            'requests': b.requests[0].tolist(), 'unavailable': b.unavailable[0].tolist(),
            'ml': b.ml[0].tolist(), 'greedy_length': int(b.greedy_length[0]),
            'rejected_at': int(b.rejected_at[0])}


def assert_equals_engine(episodes_csv: Path, measures: dict, cfg: SessionConfig,
                         upto: int | None = None) -> None:
    """episodes.csv holds exactly the engine's per-episode arrays for ``cfg`` (first
    ``upto`` episodes)."""
    df = read_episodes_csv(episodes_csv)
    eng = engine_columns(cfg)
    k = upto or cfg.episodes
    assert len(df) == k
    assert df['steps'].tolist() == eng['steps'][:k]
    assert df['reached'].tolist() == eng['reached'][:k]
    assert df['mode'].tolist() == eng['mode'][:k]
    assert df['guided'].tolist() == [m == MODE_GUIDED for m in eng['mode'][:k]]
    assert df['helped'].tolist() == eng['helped'][:k]
    assert df['requests'].tolist() == eng['requests'][:k]
    assert df['advice_unavailable'].tolist() == eng['unavailable'][:k]
    assert df['ml'].tolist()[1:] == eng['ml'][:k - 1]        # ML before = ML after the last
    after = df['ml_after'].tolist()
    assert after[:k - 1] == eng['ml'][:k - 1]
    if upto is None:
        assert after[-1] == eng['ml'][-1]
        assert measures['greedy_length'] == eng['greedy_length']
        assert measures['rejected_at'] == eng['rejected_at']
        assert measures['hs'] == sum(eng['helped'])


@pytest.fixture(scope='module')
def bags(tmp_path_factory) -> dict[str, tuple[Path, SessionConfig, SessionResult]]:
    root = tmp_path_factory.mktemp('synthetic')
    out = {}
    for name, cfg in CASES.items():
        res = write_session_bag(cfg, root / name)
        out[name] = (root / name, cfg, res)
    return out


def test_the_cases_exercise_what_they_should(bags):
    assert 0 < bags['ccrl_random_rejects'][2].rejected_at <= 30
    limited = bags['ccrl_limited'][2]
    assert limited.hs > 0 and sum(e.unavailable for e in limited.episodes) > 0
    assert bags['ia_expert'][2].hs > 0
    combined = bags['combined_limited'][2]
    assert combined.hs > 0 and any(e.mode == MODE_GUIDED for e in combined.episodes)


@pytest.mark.parametrize('case', sorted(CASES))
def test_analyze_equals_the_engine_and_the_audit_conforms(case, bags, tmp_path):
    path, cfg, ref = bags[case]
    analyses, _ = analyze([str(path)], str(tmp_path), plots=False, html=False)
    a = analyses[0]
    assert a.run.warnings == []
    assert_equals_engine(tmp_path / 'episodes.csv', a.measures, cfg)
    df = read_episodes_csv(tmp_path / 'episodes.csv')
    # IR, T_c, T_p as the reference supervisor computed them (exact floats).
    sup = Supervisor(cfg.method, cfg.env.max_steps)
    for e, row in zip(ref.episodes, df.itertuples()):
        d = sup.decide()
        for got, want in ((row.ir, d.ir), (row.t_c, d.t_c), (row.t_p, d.t_p)):
            assert (math.isnan(got) and math.isnan(want)) or got == want
        sup.record(e.steps, e.reached, e.helped)
    m = a.measures
    assert (m['ar'], m['hs'], m['sp']) == (ref.ar, ref.hs, ref.success)
    assert m['greedy_length'] == ref.greedy_length
    assert a.audit is not None and a.audit.conforms, a.audit.report()
    assert a.audit.counts['transitions'] == sum(ref.steps)
    assert a.audit.counts['decisions'] == cfg.episodes


def test_greedy_path_is_the_replayed_q_tables(bags):
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    path, cfg, ref = bags['ia_expert']
    run = load_run(path)
    q = run.replay_q()
    assert np.array_equal(q, ref.q)               # the learner's final Q, bit for bit
    cells, length = run.greedy_path(q)
    assert length == ref.greedy_length
    if length > 0:
        assert len(cells) == length + 1 and cells[-1] == run.world.goal


def test_analyze_without_advice_events(tmp_path):
    cfg = CASES['ccrl_limited']
    write_session_bag(cfg, tmp_path / 'b', events=False)
    analyses, _ = analyze([str(tmp_path / 'b')], str(tmp_path / 'out'), plots=False,
                          html=False)
    assert_equals_engine(tmp_path / 'out' / 'episodes.csv', analyses[0].measures, cfg)
    df = read_episodes_csv(tmp_path / 'out' / 'episodes.csv')
    assert df['advice_answered'].isna().all()
    result = analyses[0].audit
    assert result is not None and result.conforms
    assert any('no request_advice/_service_event' in n for n in result.notes)


# -- tampering: the audit names the first place -------------------------------------------

def _values(msg) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.values}


def _set(msg, key: str, value: str):
    for kv in msg.values:
        if kv.key == key:
            kv.value = value
    return msg


def test_audit_names_a_changed_mode(bags, tmp_path):
    path, cfg, ref = bags['ccrl_random_rejects']
    n = next(e.episode for e in ref.episodes if e.mode == MODE_GUIDED)

    def edit(topic, _i, msg):
        if topic.endswith('/mode') and _values(msg).get('episode') == str(n):
            return _set(msg, 'mode', '0')
        return None

    copy_bag(path, tmp_path / 'bad', edit)
    result = audit(tmp_path / 'bad')
    assert not result.conforms
    first = result.departures[0]
    assert (first.check, first.episode, first.step) == ('supervisor decision', n, None)
    assert 'recorded mode autonomous, but the rules give guided' in first.message
    assert f'episode {n} (supervisor decision)' in result.summary()


def test_audit_names_a_changed_observation_cell(bags, tmp_path):
    path, cfg, ref = bags['ccrl_random_rejects']
    n = next(e.episode for e in ref.episodes if e.episode > 2 and e.steps > 20)
    t = 17                 # the 18th move of episode n: the observation with step t + 1

    def edit(topic, _i, msg):
        if not topic.endswith('/observation'):
            return None
        d = msg.data.copy()
        if int(d[0]) == n and int(d[1]) == t + 1:
            d[2] = (d[2] + 1) % 10
            msg.data = d
            return msg
        return None

    copy_bag(path, tmp_path / 'bad', edit)
    result = audit(tmp_path / 'bad', limit=5)
    first = result.departures[0]
    assert (first.check, first.episode, first.step) == ('simulator transition', n, t)
    assert 'the world gives cell' in first.message


def test_audit_names_an_advised_move_not_executed(bags, tmp_path):
    path, cfg, ref = bags['ia_expert']
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    run = load_run(path)
    call = next(c for ep in run.episodes for cs in ep.calls.values() for c in cs
                if c.move is not None)

    def edit(topic, _i, msg):
        if not topic.endswith('/action'):
            return None
        d = msg.data.copy()
        if (int(d[0]), int(d[1])) == (call.episode, call.step) and int(d[2]) >= 0:
            d[2] = (int(d[2]) + 1) % 6
            msg.data = d
            return msg
        return None

    copy_bag(path, tmp_path / 'bad', edit)
    first = audit(tmp_path / 'bad').departures[0]
    assert (first.check, first.episode, first.step) == ('learner', call.episode, call.step)
    assert f'the advice was {call.move}' in first.message


def test_audit_names_a_wrong_summary_and_a_wrong_ir(bags, tmp_path):
    path, cfg, ref = bags['ccrl_limited']
    n = next(e.episode for e in ref.episodes if e.helped > 0)

    def edit_summary(topic, _i, msg):
        if topic.endswith('/episode_summary') and _values(msg)['episode'] == str(n):
            return _set(msg, 'helped', str(int(_values(msg)['helped']) + 1))
        return None

    copy_bag(path, tmp_path / 'bad1', edit_summary)
    first = audit(tmp_path / 'bad1').departures[0]
    assert (first.check, first.episode) == ('episode summary', n)
    assert 'helped' in first.message

    def edit_ir(topic, _i, msg):
        if topic.endswith('/mode') and _values(msg)['episode'] == '12':
            return _set(msg, 'ir', repr(float(_values(msg)['ir']) + 1e-9))
        return None

    copy_bag(path, tmp_path / 'bad2', edit_ir)
    first = audit(tmp_path / 'bad2').departures[0]
    assert (first.check, first.episode) == ('supervisor decision', 12)
    assert 'IR' in first.message


def test_audit_against_another_world_file(bags, tmp_path):
    path, cfg, ref = bags['autonomous']
    from ccrl_ros.core.world import GridWorld
    world = yaml.safe_load(open(load_world('I').source))
    for i in range(len(world['obstacles'])):   # one obstacle less, same shortest path
        data = dict(world, obstacles=world['obstacles'][:i] + world['obstacles'][i + 1:])
        if GridWorld.from_mapping(data, check_optimal=False).shortest_path_length() == \
                world['optimal_length']:
            break
    alt = tmp_path / 'world.yaml'
    alt.write_text(yaml.safe_dump(data))
    result = audit(path, world=str(alt))
    assert not result.conforms
    assert result.departures[0].check == 'configuration'
    assert 'obstacles' in result.departures[0].message


def test_a_bag_given_twice_or_through_an_alias_counts_once(bags, tmp_path, capsys):
    from argparse import Namespace

    import shutil
    from ccrl_ros.cli.analyze import run_bags as run_cli
    a, b = bags['ia_expert'][0], bags['autonomous'][0]
    shutil.copytree(a, tmp_path / 'copy_of_a')    # the same recording in another folder
    given = [str(a), str(b), f'{a}/.', f'{a}/../{a.name}', str(a / f'{a.name}.mcap'),
             str(tmp_path / 'copy_of_a'), str(b)]
    analyses, comparison = analyze(given, str(tmp_path / 'out'), plots=False, html=False,
                                   audit=False)
    assert [x.run.path for x in analyses] == [a, b]
    assert comparison is not None and comparison['sessions'].tolist() == [1, 1]
    assert len(pd.read_csv(tmp_path / 'out' / 'runs.csv')) == 2
    args = Namespace(bags=given, out=str(tmp_path / 'cli'), namespace=None, w1=0.5,
                     group='all', no_audit=True)
    assert run_cli(args) == 0
    err = capsys.readouterr().err
    assert f'{a}: given 5 times (also as {a}/., {a}/../{a.name}, ' in err, err
    assert f'{b}: given 2 times (also as {b}); the same recording, counted once' in err, err
