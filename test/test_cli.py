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
    out = ccrl('run', '--world', 'III')
    assert out.returncode == 2 and 'unknown world' in out.stderr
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
