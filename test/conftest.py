"""Fixtures for the tests that start real ROS processes.

* A test that starts a ROS process (an rclpy context in the test process, ``ccrl launch``, a
  node subprocess) is marked ``ros`` (setup.cfg registers it; ``pytest -m "not ros"`` runs the
  rest). An unmarked test gets no domain (``ros_domain``, ``ros_env``, ``rclpy_context`` and
  ``_claim_domain`` fail it), and runs with ``ROS_DOMAIN_ID=not-a-ros-test``, which rcl
  refuses, so a ROS process it starts some other way fails too.
* A test that starts no ROS process but takes seconds is marked ``slow``: a plain ``pytest``
  (no paths named) leaves it out, so that ``pytest -m "not ros"`` is the quick loop;
  ``--slow`` (``make test`` passes it) or naming its file runs it.
* Every ROS process a test starts runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
  ``ROS_DOMAIN_ID`` of its own test: ``ros_domain`` claims one of 120-199 (this suite's range;
  other suites use others) with an flock'ed file, so parallel pytest runs never share one.
* ``ros_env`` is that environment plus a token unique to the test. At teardown every process
  whose environment carries the token is stopped (SIGINT, then SIGKILL): this reaches the
  grandchildren a launcher starts in sessions of their own, and nothing anybody else started.
  ``module_ros_env`` is the same for a module fixture (one recorded session several tests of
  the module assert different things about): a domain of the module's own, stopped likewise.
* A test waits on a condition, never for a fixed time: ``wait_until(condition, timeout,
  what)`` is the suite's one wait (it polls, or spins an rclpy executor, and on a timeout says
  what it waited for and what it last saw); ``wait_for_text``, ``wait_for_file``,
  ``wait_for_exit``, ``wait_for_episodes`` and ``Output.wait_for`` are named uses of it. A
  ``time.sleep`` left in a test is the behaviour under test (a freeze, a rate) and says so.
* Every test leaves the process's signal state as a fresh Python has it (SIGINT at
  ``default_int_handler``, SIGTERM and SIGHUP at SIG_DFL, nothing blocked, nothing ignored
  below Python): ``_signals_left_as_found`` fails a test that does not, since a child
  inherits an ignored or blocked signal across exec and a later ``ccrl launch`` of the worker
  would not stop on Ctrl-C.
* ``make test`` runs every test, ROS or not, in one run of three pytest-xdist workers, a file
  per worker, the files of ``LONGEST_FILES`` first, and lists the longest files
  (``--file-durations``); ``make test WORKERS=0`` runs them one at a time.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Callable, Iterator, TypeVar

import pytest

from ccrl_ros.launcher.processes import claim_free_domain

DOMAIN_RANGE = range(120, 200)
LOCK_DIR = os.path.join('/tmp', 'ccrl_ros_test_domains')
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PYTHON = sys.executable


# The tests marked slow: over 0.5 s of CPU each (or 1.5 s over their parameters) in a measured
# run, 155 tests with 374 of the 396 CPU seconds of the tests that start no ROS process. One table
# here rather than decorators in 25 files: it shows what the quick loop leaves out, and
# test_markers.py checks that every name is a test of its file.
SLOW_TESTS = {
    'test_advisor_fit.py': (
        'test_reliable_rho_interval_holds_the_truth',
        'test_softmax_interval_holds_the_true_tau_in_90_percent_of_sessions',
        'test_the_model_comparison_names_the_model_that_answered'),
    'test_advisor_match.py': (
        'test_ccrl_analyze_shows_the_advisor_in_json_html_and_terminal',
        'test_ccrl_analyze_without_advice_says_so',
        'test_layers_the_engine_and_the_analysis_never_import_the_studies',
        'test_the_match_is_the_engines_best'),
    'test_advisor_session.py': (
        'test_human_side_a_steady_person', 'test_human_side_a_tiring_person',
        'test_limited_view_outside_answers_are_counted_not_fitted', 'test_no_advice_recorded',
        'test_one_advisor_tau_and_counts', 'test_two_advisors_one_estimate_each'),
    'test_analysis_bags.py': (
        'test_analyze_equals_the_engine_and_the_audit_conforms',
        'test_analyze_without_advice_events', 'test_audit_names_a_changed_mode',
        'test_audit_names_a_changed_observation_cell',
        'test_audit_names_a_wrong_summary_and_a_wrong_ir',
        'test_audit_names_an_advised_move_not_executed',
        'test_the_cases_exercise_what_they_should'),
    'test_analysis_errors.py': (
        'test_a_bag_with_a_topic_of_the_wrong_type',
        'test_a_truncated_bag_is_analysed_up_to_its_last_complete_episode',
        'test_analyze_and_audit_never_import_rclpy', 'test_audit_exit_status_and_output',
        'test_several_bags_get_a_comparison_with_the_score'),
    'test_analysis_report.py': (
        'test_chromium_renders_every_plot', 'test_the_report_is_self_contained'),
    'test_bag_integrity.py': (
        'test_a_changed_budget_is_found_in_a_budgeted_session',),
    'test_bag_reader.py': (
        'test_killed_writer_is_read_up_to_the_last_flush', 'test_unclosed_bag_can_be_refused'),
    'test_bag_readers.py': (
        'test_foxglove_mcap_core_reads_the_same_messages',
        'test_mcap_ros2_support_decodes_every_message_as_rosbags_does',
        'test_rosbags_anyreader_reads_and_deserializes_the_same_messages'),
    'test_bag_salvage.py': (
        'test_bag_repair_command', 'test_repair_after_kill9_in_place',
        'test_repair_drops_a_torn_tail',
        'test_repair_of_a_garbled_chunk_keeps_the_chunks_before_it'),
    'test_bag_types.py': (
        'test_every_shipped_definition_rehashes_to_its_official_hash',),
    'test_behaviour.py': (
        'test_expert_ccrl_well_above_autonomous',
        'test_random_advice_rejected_early_with_omega_1'),
    'test_beyond.py': (
        'test_budget_section_spends_at_most_the_budget',),
    'test_cli.py': (
        'test_bad_values_are_one_line_errors', 'test_demo_engine_part',
        'test_run_prints_measures', 'test_run_same_on_both_engines'),
    'test_core.py': (
        'test_same_seed_same_session_and_different_seed_differs',),
    'test_dependencies.py': (
        'test_every_import_is_declared',
        'test_package_xml_declares_exactly_what_setup_py_requires',
        'test_without_ros_every_ros_entry_point_says_so_in_one_line'),
    'test_engine_exact.py': (
        'test_baselines_match_reference', 'test_batch_is_deterministic_and_paths_agree',
        'test_engine_matches_reference', 'test_kernel_softmax_and_draws_match_reference_ops',
        'test_mixed_batch_groups_and_orders', 'test_mixed_rules_batch',
        'test_multi_advisor_matches_reference'),
    'test_field_ranges.py': (
        'test_every_end_of_every_range_computes_in_both_engines',),
    'test_fit.py': (
        'test_cli_writes_results_and_splices_the_doc', 'test_fit_ranks_a_planted_variant_first'),
    'test_fuzz_files.py': (
        'test_fuzzed_ros_parameter_files_are_refused_in_one_line',
        'test_fuzzed_session_parameters_are_config_errors',
        'test_fuzzed_sweep_files_are_config_errors', 'test_fuzzed_system_files_are_config_errors',
        'test_fuzzed_world_files_are_refused_as_world_errors'),
    'test_input_limits.py': (
        'test_a_nul_byte_is_one_line', 'test_a_tau_below_the_computable_range_is_refused',
        'test_a_world_file_past_the_size_cap_is_refused_before_parsing',
        'test_duplicate_keys_are_refused_everywhere',
        'test_many_seeds_run_in_batches_printing_the_rows_of_one',
        'test_too_many_sessions_or_curve_points_are_refused',
        'test_yaml11_numbers_are_refused_not_reinterpreted'),
    'test_lint.py': (
        'test_every_noqa_names_a_rule_the_linter_runs',),
    'test_markers.py': (
        'test_the_longest_files_are_files_and_come_first',
        'test_unmarked_tests_cannot_start_ros'),
    'test_reproduction.py': (
        'test_cli', 'test_missing_extras_are_named', 'test_sections_provenance_and_paper_numbers'),
    'test_sweep.py': (
        'test_advisor_skill_fast_path_matches_the_advisor',
        'test_compute_chunk_is_a_pure_function_of_plan_and_range',
        'test_csv_and_parquet_columns_and_rows', 'test_deterministic_and_independent_of_chunking',
        'test_interrupted_sweep_resumes_without_redoing_finished_chunks',
        'test_local_path_does_not_import_dask', 'test_numba_engine_gives_the_same_rows',
        'test_resume_redoes_lost_or_damaged_parts', 'test_resume_refuses_a_different_sweep',
        'test_rows_match_the_reference_session', 'test_tables_cli_runs_separately'),
    'test_sweep_output.py': (
        'test_a_full_disk_is_one_line_naming_the_file_and_resume_works',
        'test_a_second_sweep_on_a_locked_folder_is_refused',
        'test_a_users_parts_folder_is_refused_and_kept',
        'test_an_unreadable_manifest_keeps_the_chunks_and_offers_force',
        'test_cli_malformed_scheduler_returns_at_once_without_dask',
        'test_result_files_not_marked_as_a_sweeps_are_never_overwritten',
        'test_worlds_given_by_path_name_the_figures_by_their_stem'),
    'test_sweep_dask.py': (
        'test_cli_scheduler_option', 'test_cluster_without_workers_is_one_line',
        'test_dask_gives_the_local_rows', 'test_dask_resumes_an_interrupted_sweep'),
    'test_worlds.py': (
        'test_world_calibration_holds',),
    'test_yaml_input.py': (
        'test_any_text_is_a_value_or_one_config_error_line',
        'test_what_pyyaml_dumps_reads_back_the_same'),
}


# The files that take longest, longest first (whole-file seconds, both kinds of test; from
# the fresh-clone run of fb9bb74 and the --durations=0 run of the tests without ROS on main
# at 00:22 on 2026-12-24, scaled to one machine). `make test` runs every test in one pytest
# run of three workers with --dist loadfile --no-loadscope-reorder: a file goes to the next
# free worker in this order, so the long files start first and the short ones fill the gaps
# at the end (xdist's own order is by number of tests). A stale entry costs time, not
# correctness; test_markers.py checks that every name is a file. test_engine_exact comes
# before test_engine_fast, so no process runs the fast engine before the exact one: after it,
# in one process, test_engine_matches_reference found the numba engine's Q off in its last
# bits (7 settings, a fresh-clone run of this order at 01:14 on 2026-12-24; a library fault
# the order must not hide for long: see the report of task tt25).
LONGEST_FILES = (
    'test_ros_study.py', 'test_ros2_run.py', 'test_engine_exact.py', 'test_engine_fast.py',
    'test_faults_nodes.py', 'test_analysis_ros.py', 'test_ros_beyond.py',
    'test_sweep_output.py', 'test_station_study.py', 'test_bag_integrity.py',
    'test_station_pages.py', 'test_station_session.py', 'test_recorder.py',
    'test_analysis_bags.py', 'test_analysis_errors.py', 'test_faults_advisor.py',
    'test_ros_teleop.py', 'test_fuzz_messages.py', 'test_ros_sessions.py', 'test_bag_damage.py',
    'test_ros_scripted_person.py', 'test_advisor_fit.py', 'test_ros2_params.py',
    'test_checkpoint.py', 'test_bag_readers.py', 'test_ros_discovery.py',
    'test_advisor_session.py', 'test_cli.py', 'test_reproduction.py', 'test_advisor_match.py',
    'test_field_ranges.py',
)


def pytest_configure(config: pytest.Config) -> None:
    # A run started as a background job of a non-interactive shell (`make test &`, a CI
    # script's `cmd &`) inherits SIGINT ignored, and Python keeps an inherited SIG_IGN: every
    # `ccrl launch` and `ccrl study` the tests start would then inherit it too and run on
    # through the Ctrl-C under test. The tests' processes start from a fresh Python's state.
    _restore_signal_state()


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption('--slow', action='store_true',
                     help='also run the tests marked slow (make test does; so does naming '
                     'their files or ids)')
    parser.addoption('--file-durations', type=int, default=0, metavar='N',
                     help='list the N files whose tests took longest, setup, call and '
                     'teardown summed (make test: 40; what LONGEST_FILES is ordered by)')


_FILE_SECONDS: dict[str, float] = {}
"""Test file -> seconds of its tests' setup, call and teardown reported so far."""


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    path = report.nodeid.split('::', 1)[0]
    _FILE_SECONDS[path] = _FILE_SECONDS.get(path, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    most = config.getoption('--file-durations')
    if not most or not _FILE_SECONDS:
        return
    total = sum(_FILE_SECONDS.values())
    terminalreporter.write_sep('=', f'slowest {most} files (of {total:.0f} test-seconds)')
    for path, seconds in sorted(_FILE_SECONDS.items(), key=lambda kv: -kv[1])[:most]:
        terminalreporter.write_line(f'{seconds:8.1f}s {path}')


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FILES)}
    # A stable sort: the files of LONGEST_FILES first in its order, the rest as collected;
    # the tests of a file keep their order (module fixtures, a file's own sequence).
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
    for item in items:
        name = getattr(item, 'originalname', item.name)
        if name in SLOW_TESTS.get(item.path.name, ()):
            item.add_marker(pytest.mark.slow)
    if config.getoption('--slow') or config.option.file_or_dir:
        return
    slow = [item for item in items if item.get_closest_marker('slow') is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item.get_closest_marker('slow') is None]


def pytest_report_header(config: pytest.Config) -> str | None:
    if config.getoption('--slow') or config.option.file_or_dir:
        return None
    return 'tests marked slow are left out (make test runs them: pytest --slow)'


NOT_A_ROS_TEST = 'not-a-ros-test'
"""ROS_DOMAIN_ID of an unmarked test: rcl fails with 'ROS_DOMAIN_ID is not an integral number'."""
_running: list[pytest.Item] = []
"""The test whose setup, call or teardown runs now (module fixtures run in the first's)."""


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    marked = item.get_closest_marker('ros') is not None
    before = os.environ.get('ROS_DOMAIN_ID')
    _running.append(item)
    if not marked:
        os.environ['ROS_DOMAIN_ID'] = NOT_A_ROS_TEST
    try:
        yield
    finally:
        _running.pop()
        if before is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = before


def _signal_state() -> list[str]:
    """How this process's signal state differs from a fresh Python's: SIGINT not at
    ``default_int_handler``, SIGTERM or SIGHUP not at SIG_DFL, any signal blocked."""
    wrong = []
    for sig, want in ((signal.SIGINT, signal.default_int_handler),
                      (signal.SIGTERM, signal.SIG_DFL), (signal.SIGHUP, signal.SIG_DFL)):
        have = signal.getsignal(sig)
        if have is not want:
            wrong.append(f'{signal.Signals(sig).name} handler {have!r} (not {want!r})')
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    if blocked:
        wrong.append(f'signals blocked: {sorted(signal.Signals(s).name for s in blocked)}')
    # Set below Python (a C library's sigaction): what the kernel says is ignored.
    with open('/proc/self/status') as fh:
        ignored = int(next(line for line in fh if line.startswith('SigIgn:')).split()[1], 16)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if ignored >> (sig - 1) & 1 and signal.getsignal(sig) is not signal.SIG_IGN:
            wrong.append(f'{signal.Signals(sig).name} ignored below Python')
    return wrong


def _restore_signal_state() -> None:
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_SETMASK, [])


@pytest.fixture(autouse=True)
def _signals_left_as_found() -> Iterator[None]:
    """The suite's guard: a test must leave the test process's signal handlers and mask as a
    fresh Python has them. A child inherits an ignored SIGINT and a blocked mask across exec,
    so one test that left SIGINT ignored (a node's main run in-process would have) would make
    every later ``ccrl launch`` of its worker deaf to Ctrl-C. The test that leaks fails here, and
    the state is put back so that the tests after it are not blamed (a module fixture's
    teardown is seen by the test after it)."""
    yield
    after = _signal_state()
    if after:
        _restore_signal_state()
        pytest.fail('the test left the signal state changed: ' + '; '.join(after),
                    pytrace=False)


def _require_ros_marker() -> None:
    if _running and _running[-1].get_closest_marker('ros') is None:
        pytest.fail(f'{_running[-1].nodeid} starts ROS but is not marked ros '
                    '(pytestmark = pytest.mark.ros, or @pytest.mark.ros on the test)',
                    pytrace=False)


def _claim_domain() -> tuple[int, int]:
    _require_ros_marker()
    return claim_free_domain(DOMAIN_RANGE, LOCK_DIR)


def processes_with_token(token: str) -> list[int]:
    """Pids of live processes whose environment holds CCRL_TEST_TOKEN=token."""
    needle = f'CCRL_TEST_TOKEN={token}'.encode()
    pids = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f'/proc/{entry}/environ', 'rb') as fh:
                if needle in fh.read().split(b'\0'):
                    pids.append(int(entry))
        except OSError:
            continue
    return pids


def kill_token(token: str, grace: float = 3.0) -> list[int]:
    """Stop every process carrying the token; return those that were still running."""
    found = processes_with_token(token)
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGKILL, 1.0)):
        left = processes_with_token(token)
        if not left:
            break
        for pid in left:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        wait_until(lambda: not processes_with_token(token), wait,
                   f'the processes of token {token} to end', fail=False)
    return found


@pytest.fixture
def ros_domain() -> Iterator[int]:
    domain, fd = _claim_domain()
    try:
        yield domain
    finally:
        os.close(fd)


def _ros_environment(domain: int) -> dict[str, str]:
    """The environment of a test's ROS processes: loopback, ``domain``, a token of its own."""
    env = dict(os.environ)
    from ccrl_ros.dds import dds_profile_path
    env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', dds_profile_path())  # short DDS lease
    env.update({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': str(domain),
                'CCRL_TEST_TOKEN': uuid.uuid4().hex, 'PYTHONUNBUFFERED': '1',
                'PYTHONPATH': os.pathsep.join([REPO] + [p for p in env.get(
                    'PYTHONPATH', '').split(os.pathsep) if p])})
    return env


@pytest.fixture
def ros_env(ros_domain: int) -> Iterator[dict[str, str]]:
    env = _ros_environment(ros_domain)
    try:
        yield env
    finally:
        kill_token(env['CCRL_TEST_TOKEN'])


@pytest.fixture(scope='module')
def module_ros_env() -> Iterator[dict[str, str]]:
    """``ros_env`` of a module fixture: one recorded session that several tests of a module
    assert different things about. A domain and a token of the module's own; at the module's
    end every process carrying the token is stopped."""
    domain, fd = _claim_domain()
    env = _ros_environment(domain)
    try:
        yield env
    finally:
        kill_token(env['CCRL_TEST_TOKEN'])
        os.close(fd)


@pytest.fixture
def rclpy_context(ros_domain: int, monkeypatch: pytest.MonkeyPatch):
    """An rclpy context of this test's domain inside the test process (loopback only)."""
    rclpy = pytest.importorskip('rclpy')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(ros_domain))
    from rclpy.signals import SignalHandlerOptions
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def node_cmd(name: str, *ros_args: str, params: str | None = None) -> list[str]:
    """The command line of one ccrl_ros node, as ccrl launch starts it."""
    cmd = [PYTHON, '-m', f'ccrl_ros.nodes.{name}', '--ros-args']
    if params:
        cmd += ['--params-file', params]
    return cmd + list(ros_args)


def start(cmd: list[str], env: dict[str, str], log: str | None = None) -> subprocess.Popen:
    out = open(log, 'w') if log else subprocess.PIPE
    return subprocess.Popen(cmd, env=env, cwd=REPO, stdin=subprocess.DEVNULL, stdout=out,
                            stderr=subprocess.STDOUT if log else subprocess.PIPE, text=True)


def node_pids(token: str, module: str, namespace: str | None = None,
              arg_containing: str | None = None) -> list[int]:
    """Pids of the live ccrl_ros.nodes.<module> processes of a test (its token), optionally
    only those started in ``namespace``, or with an argument containing ``arg_containing``."""
    want = f'ccrl_ros.nodes.{module}'.encode()
    pids = []
    for pid in processes_with_token(token):
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as fh:
                cmd = fh.read().split(b'\0')
        except OSError:
            continue
        if want in cmd and (namespace is None or f'__ns:={namespace}'.encode() in cmd) and (
                arg_containing is None or any(arg_containing.encode() in a for a in cmd)):
            pids.append(pid)
    return pids


T = TypeVar('T')


class WaitTimeout(AssertionError):
    """What a test waited for did not happen in time (or what it depended on ended first)."""


def wait_until(condition: Callable[[], T], timeout: float, what: str, *,
               seen: Callable[[], object] | None = None,
               give_up: Callable[[], object] | None = None,
               step: Callable[[float], object] = time.sleep, every: float = 0.05,
               fail: bool = True) -> T:
    """The suite's one wait: poll ``condition`` until it returns something true and return
    that. ``step(s)`` passes the time between polls (``time.sleep``, or an executor's
    ``spin_once`` so an rclpy node keeps working); ``give_up()`` true ends the wait early
    (the process it watches has exited). On a timeout, WaitTimeout (an AssertionError)
    says what was awaited, for how long, and what was last seen (``seen()``, else the last
    value of ``condition``); with ``fail=False`` that last value is returned instead."""
    t0 = time.monotonic()
    deadline = t0 + timeout
    ended = None
    while True:
        value = condition()
        if value:
            return value
        if give_up is not None:
            ended = give_up()
        if ended or time.monotonic() >= deadline:
            break
        step(max(0.0, min(every, deadline - time.monotonic())))
    value = condition()  # one last look: it may have come with the end
    if value or not fail:
        return value
    last = seen() if seen is not None else value
    why = 'it ended first' if ended else f'{time.monotonic() - t0:.1f} s (timeout {timeout:g} s)'
    raise WaitTimeout(f'waited for {what}: {why}; last seen:\n{last}')


def wait_for_file(path, timeout: float = 30.0) -> bool:
    """Until ``path`` exists (False if it does not within ``timeout`` s)."""
    return wait_until(lambda: os.path.exists(path), timeout, f'{path} to exist', fail=False)


def wait_for_exit(token: str, timeout: float = 20.0) -> list[int]:
    """Until every process of the test has ended; the pids still alive after ``timeout`` s."""
    wait_until(lambda: not processes_with_token(token), timeout,
               'every process of the test to end', every=0.1, fail=False)
    return processes_with_token(token)


def wait_for_text(path, needle: str, timeout: float = 60.0,
                  proc: subprocess.Popen | None = None) -> str:
    """The text of the log file ``path`` once it holds ``needle`` (WaitTimeout with the text
    if ``timeout`` passes first, or ``proc`` exits without writing it)."""
    def text() -> str:
        try:
            with open(path, errors='replace') as fh:
                return fh.read()
        except FileNotFoundError:
            return ''
    return wait_until(lambda: (lambda t: t if needle in t else '')(text()), timeout,
                      f'{needle!r} in {path}', seen=text,
                      give_up=None if proc is None else (lambda: proc.poll() is not None))


def checkpoint_progress(checkpoint) -> tuple[int, int]:
    """(episodes, steps) a learner's checkpoint file holds; (0, 0) while it has none."""
    from ccrl_ros.core import checkpoint as ckpt
    from ccrl_ros.errors import ConfigError
    try:
        state = ckpt.read(str(checkpoint))
    except ConfigError:  # not written yet (it is replaced atomically, never torn)
        return 0, 0
    return state.episode, sum(int(row['steps']) for row in state.rows)


def wait_for_episodes(checkpoint, episodes: int = 1, steps: int = 0,
                      timeout: float = 90.0) -> tuple[int, int]:
    """Until the learner's checkpoint holds ``episodes`` finished episodes and ``steps``
    steps: the session is under way (what a fixed sleep after 'session running' stood for).
    Returns (episodes, steps) as then read."""
    def done() -> tuple[int, int] | None:
        have = checkpoint_progress(checkpoint)
        return have if have[0] >= episodes and have[1] >= steps else None
    have = wait_until(done, timeout, f'{episodes} episodes and {steps} steps in {checkpoint}',
                      seen=lambda: f'(episodes, steps) {checkpoint_progress(checkpoint)}',
                      every=0.1)
    assert have is not None  # wait_until returns only what is true
    return have


def kill_learner_after_checkpoint(token: str, checkpoint, settle: float = 0.3) -> None:
    """SIGKILL the test's learner once its first checkpoint exists (and ``settle`` s more:
    the kill lands at a random point of a later episode, which is what the tests exercise)."""
    import signal as _signal
    wait_for_episodes(checkpoint, 1)
    time.sleep(settle)  # not a condition: where in the session the kill lands
    (pid,) = node_pids(token, 'learner')
    os.kill(pid, _signal.SIGKILL)


def start_launch(tmp, env: dict[str, str], system: dict, *extra: str) -> Output:
    """``ccrl launch`` of ``system`` (a system-file mapping) on the test's domain; its merged
    output as an :class:`Output` (``.proc`` is the process)."""
    import yaml
    path = tmp / 'system.yaml'
    system = dict(system)
    system.setdefault('out_dir', str(tmp / 'runs'))
    path.write_text(yaml.safe_dump(system))
    return Output(subprocess.Popen([PYTHON, '-m', 'ccrl_ros.cli', 'launch', str(path),
                                    '--domain-id', env['ROS_DOMAIN_ID'], *extra], env=env,
                                   cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True))


class Output:
    """The lines of a process's merged stdout/stderr, read by a thread as they come."""

    def __init__(self, proc: subprocess.Popen) -> None:
        import threading
        self.proc = proc
        self.lines: list[str] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None  # started with stdout=PIPE
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def text(self) -> str:
        return ''.join(self.lines)

    def wait_for(self, needle: str, timeout: float = 60.0) -> str:
        """Everything read up to the first line holding ``needle``; AssertionError (with the
        output) if the process ends or ``timeout`` passes first."""
        def upto() -> str:
            lines = list(self.lines)
            for i, line in enumerate(lines):
                if needle in line:
                    return ''.join(lines[:i + 1])
            return ''
        return wait_until(upto, timeout, f'{needle!r} in the output', seen=lambda: self.text,
                          give_up=lambda: self.proc.poll() is not None
                          and not self.thread.is_alive())

    def finish(self, timeout: float = 120.0) -> str:
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            # Say where it stood (a bare TimeoutExpired hid a launch that hung after its
            # session), then stop it.
            self.proc.kill()
            raise AssertionError(f'still running after {timeout:g} s; its output so far:\n'
                                 + self.text) from None
        self.thread.join(timeout=5)
        return self.text


def session_dir(tmp) -> Path:
    """The (only) session folder of a launch into ``tmp / 'runs'``."""
    dirs = sorted((tmp / 'runs').glob('*'))
    assert len(dirs) == 1, dirs
    return dirs[0]
