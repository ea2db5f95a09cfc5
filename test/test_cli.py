"""The ccrl command line: sub-commands run, and bad input is one line naming the field."""
import subprocess
import sys


def ccrl(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', *args], capture_output=True,
                          text=True, timeout=timeout)


def test_run_prints_measures():
    out = ccrl('run', '--method', 'ccrl', '--tau', '0.01', '--seeds', '2', '--episodes', '60')
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith('world I, full view, method ccrl, tau 0.01')
    assert lines[1].split() == ['seed', 'SP', 'greedy', 'final', 'HS', 'AR', 'rejected',
                                'converged']
    assert len(lines) == 4


def test_run_same_on_both_engines():
    a = ccrl('run', '--method', 'ia', '--psi', '0.5', '--episodes', '30', '--seed', '4')
    b = ccrl('run', '--method', 'ia', '--psi', '0.5', '--episodes', '30', '--seed', '4',
             '--engine', 'reference')
    assert a.returncode == b.returncode == 0
    assert a.stdout.replace('engine numba', '') == b.stdout.replace('engine reference', '')


def test_bad_values_are_one_line_errors(tmp_path):
    out = ccrl('run', '--lam', '0')
    assert out.returncode == 2
    assert out.stderr.strip() == ('ccrl run: error: command line: method.lam: got 0.0, '
                                  'allowed a number in (0, 1]')
    for extra in ((), ('--beta', '1')):     # an unknown world is named as such, beta or not
        out = ccrl('run', '--world', 'III', *extra)
        assert out.returncode == 2 and "unknown world 'III'" in out.stderr
        assert len(out.stderr.strip().splitlines()) == 1
    own = tmp_path / 'own.yaml'             # a world of one's own has no paper beta: no guess
    own.write_text('name: own\nsize: 4\nstart: [0, 0, 0]\ngoal: [3, 3, 3]\n'
                   'optimal_length: 9\nfield_of_view: {min: [0, 0, 0], max: [3, 3, 3]}\n'
                   'obstacles: []\n')
    out = ccrl('run', '--world', str(own))
    assert out.returncode == 2 and 'learner.beta: missing' in out.stderr, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    bad = tmp_path / 'cfg.yaml'
    bad.write_text('method: {tau: 0.1}\n')
    out = ccrl('run', '--config', str(bad))
    assert out.returncode == 2 and 'method.tau: unknown key' in out.stderr
    bad.write_text('method: [1, 2\n')
    out = ccrl('run', '--config', str(bad))
    assert out.returncode == 2 and 'malformed YAML at line' in out.stderr


def test_demo_engine_part():
    out = ccrl('demo', '--no-ros', '--sessions', '5')
    assert out.returncode == 0, out.stderr
    rows = [line for line in out.stdout.splitlines() if line.startswith(('CCRL', 'IA', 'auto',
                                                                         'comb'))]
    assert len(rows) == 6


def closed_pipe_run(*args, timeout=300):
    """``ccrl ARGS`` writing into a pipe nobody reads any more (``ccrl ... | head -0``): the
    read end is closed before the command starts, so its first write fails."""
    import os
    read, write = os.pipe()
    os.close(read)
    try:
        return subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', *args], stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=timeout)
    finally:
        os.close(write)


def test_a_closed_output_pipe_ends_quietly_for_every_command(tmp_path):
    from ccrl_ros.cli import COMMANDS, EXIT_BROKEN_PIPE
    # Every sub-command's --help, the top-level help, and a real command's output.
    runs = [('--help',)] + [(name, '--help') for name, _m, _h in COMMANDS]
    runs.append(('run', '--method', 'ccrl', '--tau', '0.01', '--seeds', '2',
                 '--episodes', '20'))
    for args in runs:
        out = closed_pipe_run(*args)
        assert 'Traceback' not in out.stderr and 'BrokenPipe' not in out.stderr, (args,
                                                                                  out.stderr)
        # (argparse's help ignores a failed write itself: it ends with 0.)
        allowed = (0, EXIT_BROKEN_PIPE) if '--help' in args else (EXIT_BROKEN_PIPE,)
        assert out.returncode in allowed, (args, out.returncode, out.stderr)


def test_a_broken_pipe_that_is_not_stdout_is_no_closed_output(tmp_path):
    # Review LOW: every BrokenPipeError was taken for a closed stdout and ended quietly.
    code = ('from ccrl_ros import cli\n'
            'def fail(argv):\n    raise BrokenPipeError(32, "Broken pipe")\n'
            'cli._main = fail\nraise SystemExit(cli.main([]))\n')
    with open(tmp_path / 'out.txt', 'w') as out:
        done = subprocess.run([sys.executable, '-c', code], stdout=out, stderr=subprocess.PIPE,
                              text=True, timeout=120)
    assert done.returncode == 1 and 'BrokenPipeError' in done.stderr, done.stderr
    closed = closed_pipe_run('run', '--method', 'ccrl', '--tau', '0.01', '--seeds', '2',
                             '--episodes', '20')
    from ccrl_ros.cli import EXIT_BROKEN_PIPE
    assert closed.returncode == EXIT_BROKEN_PIPE and 'Traceback' not in closed.stderr
