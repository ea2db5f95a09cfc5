"""Faults of the supervisor, the learner and the simulator, with real processes.

* Supervisor killed: the learner learns autonomously (fallback, on /diagnostics) until the
  restarted supervisor, rebuilt from the republished summaries, decides again; the session is
  what the CCRL tests give when the fallback episodes are taken as autonomous. Restarted
  within the learner's ``supervisor_timeout``, nothing changes: the reference session.
* Learner killed: resumed from its per-episode checkpoint, the session equals an
  uninterrupted one (the reference loop and the numba engine) for the same seed.
* Simulator killed: the learner times out with a clear error and exits 1; the recorder still
  closes the bag.
"""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import time

import pytest

pytest.importorskip('rclpy')

from conftest import kill_learner_after_checkpoint, node_cmd, node_pids, \
    processes_with_token, session_dir, start, start_launch, wait_for_episodes, wait_for_exit, \
    wait_for_text, wait_until

from ccrl_ros.config import SessionConfig
from ccrl_ros.core.selftests import MODE_AUTONOMOUS, Supervisor
from ccrl_ros.core.session import run_session

pytestmark = pytest.mark.ros  # every test here starts ROS processes

MIXED = {'world': 'I', 'seed': 5, 'advisor': {'tau': 0.3}, 'learner': {'beta': 1.3},
         'method': {'method': 'ccrl', 'k': 3}}
"""Guided, autonomous and (often) rejected episodes."""


def statuses(bag, topic: str) -> list[dict]:
    from ccrl_ros.bag.reader import open_bag
    out = []
    with open_bag(bag) as b:
        for _t, _s, msg in b.messages([topic]):
            for st in (msg.status if hasattr(msg, 'status') else [msg]):
                out.append({'name': st.name, 'message': st.message, 'level': int(st.level),
                            'values': {kv.key: kv.value for kv in st.values}})
    return out


def replay_decisions(cfg: SessionConfig, rows: list[dict]) -> Supervisor:
    """The core supervisor over the learner's episodes, fallback episodes taken as they ran
    (autonomous); asserts every other episode ran in the mode the core decides."""
    sup = Supervisor(cfg.method, cfg.env.max_steps)
    for row in rows:
        decision = sup.decide()
        if row['fallback']:
            assert row['mode'] == MODE_AUTONOMOUS and row['helped'] == 0, row
            sup.pending = dataclasses.replace(decision, mode=MODE_AUTONOMOUS)
        else:
            assert row['mode'] == decision.mode, (row, decision)
            assert row['ml_before'] == decision.ml, (row, decision)
        sup.record(row['steps'], row['reached'], row['helped'])
    return sup


def logged_steps(log) -> int:
    """The steps of the episodes a learner logged (``log_every`` 1: 'episode N/M: S steps')."""
    import re
    return sum(int(m) for m in re.findall(r'episode \d+/\d+: (\d+) steps', log.read_text()))


def kill_when_running(out, tmp, token: str, module: str, episodes: int = 1) -> None:
    """SIGKILL the session's ``module`` once its learner has finished ``episodes``."""
    out.wait_for('session running')
    wait_for_episodes(session_dir(tmp) / 'checkpoint.bin', episodes)
    (pid,) = node_pids(token, module)
    os.kill(pid, signal.SIGKILL)


def test_supervisor_killed_learner_falls_back_then_follows_again(tmp_path, ros_env):
    system = {'session': dict(MIXED, episodes=50),
              'nodes': {'learner': {'supervisor_timeout': 1.0}}}
    out = start_launch(tmp_path, ros_env, system)
    kill_when_running(out, tmp_path, ros_env['CCRL_TEST_TOKEN'], 'supervisor', 2)
    text = out.finish(timeout=120)
    assert out.proc.returncode == 0, text
    assert 'supervisor exited with code -9; restarting it' in text
    run = session_dir(tmp_path)
    res = json.loads((run / 'results.json').read_text())
    rows = res['episodes']
    fell_back = [r['episode'] for r in rows if r['fallback']]
    assert fell_back and res['fallback_episodes'] == len(fell_back), res['fallback_episodes']
    assert fell_back[-1] < len(rows) - 5, 'the learner follows the supervisor again'
    cfg = SessionConfig.from_mapping(res['config'])
    sup = replay_decisions(cfg, rows)
    # The restarted supervisor rebuilt the same state: its last word is the core's.
    diags = statuses(run / 'bag', '/diagnostics')
    over = [d for d in diags if d['message'].startswith('session over')][-1]['values']
    assert int(over['episodes_done']) == cfg.episodes
    assert int(over['rejected_at']) == sup.rejected_at
    learner = [d for d in diags if d['name'] == 'ccrl learner: supervisor']
    levels = [d['level'] for d in learner]  # WARN (fallback), then OK, per outage
    assert levels and levels == [1, 0] * (len(levels) // 2), learner
    assert 'learning autonomously' in learner[0]['message']
    summaries = statuses(run / 'bag', '/ccrl/episode_summary')
    replays = [s for s in summaries if s['values'].get('replay') == 'true']
    assert replays, 'the learner republished the summaries the new supervisor lacked'
    firsts = [s for s in summaries if 'replay' not in s['values']]
    assert [int(s['values']['episode']) for s in firsts] == list(range(1, cfg.episodes + 1))
    assert [s['values']['fallback'] == 'true' for s in firsts] == [r['fallback'] for r in rows]


def test_supervisor_restarted_in_time_leaves_the_session_exact(tmp_path, ros_env):
    system = {'session': dict(MIXED, episodes=30),
              'nodes': {'learner': {'supervisor_timeout': 30.0}}}
    out = start_launch(tmp_path, ros_env, system)
    kill_when_running(out, tmp_path, ros_env['CCRL_TEST_TOKEN'], 'supervisor', 1)
    text = out.finish(timeout=120)
    assert out.proc.returncode == 0, text
    res = json.loads((session_dir(tmp_path) / 'results.json').read_text())
    assert res['fallback_episodes'] == 0
    ref = run_session(SessionConfig.from_mapping(res['config']))
    assert res['steps'] == ref.steps
    assert res['modes'] == [e.mode for e in ref.episodes]
    assert res['helped'] == [e.helped for e in ref.episodes]
    assert res['rejected_at'] == ref.rejected_at


def test_learner_killed_resumes_to_the_uninterrupted_session(tmp_path, ros_env):
    system = {'session': dict(MIXED, episodes=40)}
    out = start_launch(tmp_path, ros_env, system)
    out.wait_for('session running')
    run = session_dir(tmp_path)
    checkpoint = run / 'checkpoint.bin'
    kill_learner_after_checkpoint(ros_env['CCRL_TEST_TOKEN'], checkpoint, settle=0.4)
    text = out.finish(timeout=120)
    assert out.proc.returncode == 0, text
    assert 'learner exited with code -9; restarting it (1/3, resuming' in text
    res = json.loads((run / 'results.json').read_text())
    assert 0 < res['resumed_from'] < 40, res['resumed_from']
    cfg = SessionConfig.from_mapping(res['config'])
    ref = run_session(cfg)
    assert res['steps'] == ref.steps
    assert res['modes'] == [e.mode for e in ref.episodes]
    assert res['helped'] == [e.helped for e in ref.episodes]
    assert [r['requests'] for r in res['episodes']] == [e.requests for e in ref.episodes]
    assert res['rejected_at'] == ref.rejected_at
    from ccrl_ros.engine.batch import run_batch
    batch = run_batch([cfg], engine='numba')
    assert res['steps'] == batch.steps[0].tolist()
    # The supervisor agrees on the history: one summary per episode, in order.
    summaries = [s for s in statuses(run / 'bag', '/ccrl/episode_summary')
                 if 'replay' not in s['values']]
    episodes = [int(s['values']['episode']) for s in summaries]
    assert sorted(set(episodes)) == list(range(1, 41))
    over = [d for d in statuses(run / 'bag', '/diagnostics')
            if d['message'].startswith('session over')][-1]['values']
    assert int(over['episodes_done']) == 40 and int(over['rejected_at']) == ref.rejected_at
    assert 'resuming after episode' in (run / 'logs' / 'learner.log').read_text()

    # A checkpoint of another session is refused in one line (exit 2), never a traceback.
    cmd = node_cmd('learner', '-p', f'checkpoint_path:={checkpoint}', '-p', 'seed:=6')
    proc = start(cmd[:3] + ['--resume'] + cmd[3:], ros_env)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    assert 'checkpoint of another session' in err and 'seed' in err
    assert 'Traceback' not in err and err.strip().count('\n') == 0, err


def test_simulator_killed_learner_times_out_and_the_bag_closes(tmp_path, ros_env):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    episodes: 100000\n    method:\n'
                      '      method: autonomous\n/**/learner:\n  ros__parameters:\n'
                      '    step_timeout: 3.0\n    log_every: 1\n    record: true\n')
    # step_timeout 3 s, not 1: at load 19 (ROS tests in two workers) the learner's first step
    # came before discovery had matched it with the simulator and it gave up at 1 s. record:
    # true (as the shipped file says): the learner starts once the recorder has subscribed
    # to every topic; without it a fresh-clone run's learner ran two episodes before the
    # recorder had discovered action, and the bag held 18 of their 400 actions.
    ns = ['-r', '__ns:=/sk']
    bag = tmp_path / 'bag'
    recorder = start(node_cmd('recorder', *ns, '-p', f'bag_path:={bag}'), ros_env,
                     str(tmp_path / 'recorder.log'))
    wait_for_text(tmp_path / 'recorder.log', 'recording into', 60, proc=recorder)
    simulator = start(node_cmd('simulator', *ns, params=str(params)), ros_env)
    supervisor = start(node_cmd('supervisor', *ns, params=str(params)), ros_env)
    learner = start(node_cmd('learner', *ns, params=str(params)), ros_env,
                    str(tmp_path / 'learner.log'))
    try:
        # Mid-session: over 200 steps logged ('episode N/100000: S steps, ...').
        wait_until(lambda: logged_steps(tmp_path / 'learner.log') > 200, 90,
                   'the learner to log 200 steps', give_up=lambda: learner.poll() is not None,
                   seen=lambda: (tmp_path / 'learner.log').read_text(), every=0.1)
        simulator.kill()
        t0 = time.monotonic()
        learner.wait(timeout=30)
        assert learner.returncode == 1
        assert time.monotonic() - t0 < 8  # step_timeout and slack on a loaded machine
        log = (tmp_path / 'learner.log').read_text()
        assert 'within 3 s: the simulator' in log and 'Traceback' not in log, log
        assert recorder.poll() is None
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=20)
        assert recorder.returncode == 0
        assert (bag / 'metadata.yaml').exists()
        from ccrl_ros.bag.reader import open_bag
        with open_bag(bag) as b:
            assert not b.warnings
            assert b.counts['/sk/action'] > 100
            errors = [s for s in statuses(bag, '/diagnostics') if s['level'] == 2]
            assert any('simulator' in s['message'] for s in errors), errors
    finally:
        for proc in (simulator, supervisor, learner, recorder):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=10)


def test_launch_ends_with_the_simulator_and_leaves_nothing(tmp_path, ros_env):
    system = {'session': {'world': 'I', 'episodes': 100000, 'method': {'method': 'autonomous'}}}
    out = start_launch(tmp_path, ros_env, system)
    kill_when_running(out, tmp_path, ros_env['CCRL_TEST_TOKEN'], 'simulator', 1)
    text = out.finish(timeout=60)
    assert out.proc.returncode == 1, text
    assert 'simulator exited with code -9' in text
    assert processes_with_token(ros_env['CCRL_TEST_TOKEN']) == []
    run = session_dir(tmp_path)
    assert (run / 'bag' / 'metadata.yaml').exists()


def test_a_node_started_by_hand_gets_the_short_lease(ros_env, rclpy_context):
    """Outside ccrl launch (ros2 run, ros2 launch, by hand) a node sets the Fast DDS profile
    itself: the endpoints of a killed node vanish within the 3 s lease, not Fast DDS' 20 s."""
    import rclpy
    from std_msgs.msg import Float64MultiArray
    env = dict(ros_env)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    proc = start(node_cmd('simulator', '-r', '__ns:=/by_hand'), env)
    node = rclpy.create_node('lease_watch', context=rclpy_context)
    sub = node.create_subscription(Float64MultiArray, '/by_hand/observation', lambda m: None,
                                   10)
    executor = rclpy.executors.SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    try:
        def spin(seconds: float) -> None:
            executor.spin_once(timeout_sec=seconds)
        wait_until(lambda: sub.get_publisher_count() >= 1, 30, "the simulator's publisher",
                   step=spin, seen=sub.get_publisher_count)
        assert sub.get_publisher_count() == 1
        proc.kill()
        proc.wait()
        t0 = time.monotonic()
        wait_until(lambda: sub.get_publisher_count() == 0, 30, "the killed node's endpoints "
                   'to vanish', step=spin, seen=sub.get_publisher_count)
        gone = time.monotonic() - t0
        assert gone < 10.0, f"the killed node's endpoints lived {gone:.1f} s"
    finally:
        node.destroy_node()
        if proc.poll() is None:
            proc.kill()


def test_a_killed_launcher_leaves_no_orphans_and_a_closed_bag(tmp_path, ros_env):
    """SIGKILL of ccrl launch (nothing it can catch): every node notices its parent is gone
    within a second or so and stops as on SIGINT; the recorder closes the bag."""
    system = {'session': {'world': 'I', 'episodes': 100000, 'seed': 1,
                          'method': {'method': 'ccrl'}}}
    out = start_launch(tmp_path, ros_env, system)
    out.wait_for('session running')
    wait_for_episodes(session_dir(tmp_path) / 'checkpoint.bin', 1, steps=200)
    token = ros_env['CCRL_TEST_TOKEN']
    nodes = [p for p in processes_with_token(token) if p != out.proc.pid]
    assert len(nodes) >= 5, nodes
    out.proc.kill()
    out.finish(timeout=30)
    assert wait_for_exit(token) == [], 'orphans left running'
    run = session_dir(tmp_path)
    recorder_log = (run / 'logs' / 'recorder.log').read_text()
    assert 'is gone: closing the bag' in recorder_log and 'recorder]: closed' in recorder_log
    assert (run / 'bag' / 'metadata.yaml').exists()
    from ccrl_ros.bag.reader import open_bag
    with open_bag(run / 'bag') as bag:
        assert bag.counts.get('/ccrl/action', 0) > 100
        assert not bag.warnings, bag.warnings


def test_a_killed_launchers_session_resumes_to_the_uninterrupted_one(tmp_path, ros_env):
    """ccrl launch SIGKILLed mid-session, then ``ccrl launch --resume <session>``: the learner
    continues from its checkpoint, the recording goes on in bag_2, and the two bags read as
    one run that the audit finds conforming; the results are the reference session's."""
    import subprocess

    from conftest import PYTHON, REPO
    system = {'session': dict(MIXED, episodes=60)}
    out = start_launch(tmp_path, ros_env, system)
    out.wait_for('session running')
    run = session_dir(tmp_path)
    wait_for_episodes(run / 'checkpoint.bin', 2)  # killed mid-session
    out.proc.kill()
    out.finish(timeout=30)
    assert wait_for_exit(ros_env['CCRL_TEST_TOKEN']) == []
    assert not (run / 'results.json').exists(), 'the session ended before the kill'
    proc = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'launch', '--resume', str(run),
                           '--domain-id', ros_env['ROS_DOMAIN_ID']], env=ros_env, cwd=REPO,
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    res = json.loads((run / 'results.json').read_text())
    assert 0 < res['resumed_from'] < 60, res['resumed_from']
    ref = run_session(SessionConfig.from_mapping(res['config']))
    assert res['steps'] == ref.steps
    assert res['modes'] == [e.mode for e in ref.episodes]
    assert res['helped'] == [e.helped for e in ref.episodes]
    assert (run / 'bag_2' / 'metadata.yaml').exists()
    from ccrl_ros.analysis.runs.audit import audit
    from ccrl_ros.analysis.runs.bag_episodes import load_run
    recorded = load_run(run / 'bag')
    assert recorded.complete, (recorded.missing_text(), recorded.warnings)
    assert [int(e.summary['steps']) for e in recorded.episodes] == ref.steps
    result = audit(run / 'bag')
    assert result.conforms, result.report()
    # A folder that is no session of ccrl launch is refused in one line.
    bad = subprocess.run([PYTHON, '-m', 'ccrl_ros.cli', 'launch', '--resume',
                          str(tmp_path / 'runs')],
                         env=ros_env, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'resume' in bad.stderr and '\n' not in bad.stderr.strip()


HANGING_TEARDOWN = """
import ctypes
import sys
import time

from ccrl_ros.nodes import common, simulator


class Hanging(simulator.SimulatorNode):
    teardown_timeout = 1.0

    def destroy_node(self):
        # A teardown that never ends, as rclpy's has been seen to (the fault): in Python, or
        # in C that holds the interpreter's lock, as rclpy's destroy_node once did.
        if sys.argv[1] == 'gil':
            ctypes.PyDLL(None).sleep(120)
        time.sleep(120)


sys.exit(common.run_node('simulator', Hanging, sys.argv[:1] + sys.argv[2:]))
"""


@pytest.mark.parametrize('hang', ['python', 'gil'])
def test_a_hanging_rclpy_teardown_still_ends_the_node_with_its_code(hang, tmp_path, ros_env):
    """Once the node's work is done, a teardown that hangs is cut after teardown_timeout:
    the process exits with the node's code (0 on a signal) and says where it hung, also when
    the hang holds the GIL (no Python thread runs: the old guard exited with 1, 11 s on)."""
    import subprocess
    import sys
    script = tmp_path / 'hanging.py'
    script.write_text(HANGING_TEARDOWN)
    log = tmp_path / 'out.txt'
    with open(log, 'w') as out:
        proc = subprocess.Popen([sys.executable, str(script), hang], env=ros_env, stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        wait_for_text(log, 'simulator ready', 60, proc=proc)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0, log.read_text()
    finally:
        proc.kill()
    text = log.read_text()
    if hang == 'python':
        assert 'rclpy teardown still running after 1 s: exiting with code 0' in text, text
    else:  # only faulthandler's thread could speak
        assert 'Timeout (0:00:01.500000)!' in text, text
    assert 'in destroy_node' in text, text  # the stack of the hang


GUARDED = """
import sys
import time

from ccrl_ros.nodes.common import guard_teardown

disarm = guard_teardown('ccrl launch', 3, 0.3)
if sys.argv[1] == 'disarm':
    disarm()  # the teardown ended in time: what follows is not cut
time.sleep(1.5)  # what follows the teardown: longer than the guard's 0.3 s, not a wait
print('still here')
"""


@pytest.mark.parametrize('disarmed', [True, False])
def test_the_teardown_guard_cuts_a_hang_and_not_what_follows_a_teardown(disarmed, tmp_path,
                                                                        ros_env):
    """``ccrl launch`` guards its own rclpy teardown and disarms the guard once it is over
    (the summary is printed after it)."""
    import subprocess
    import sys
    script = tmp_path / 'guarded.py'
    script.write_text(GUARDED)
    proc = subprocess.run([sys.executable, str(script), 'disarm' if disarmed else 'hang'],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    if disarmed:
        assert proc.returncode == 0 and 'still here' in proc.stdout, proc.stderr
    else:
        assert proc.returncode == 3 and 'still here' not in proc.stdout, proc.stderr
        assert 'rclpy teardown still running after 0.3 s: exiting with code 3' in proc.stderr
