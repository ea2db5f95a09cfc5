"""Inputs that could exhaust the machine or mean two things (issue 16): each is refused at once
with one line and exit 2, or means one thing. Pure: no ROS.

Every command runs in a subprocess whose address space is capped (RLIMIT_AS) and that has a
timeout, so a regression (a bomb built after all, a grid listed, a file parsed without its
cap) fails fast instead of swapping the machine.
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import tracemalloc

import pytest

from ccrl_ros import yaml_input
from ccrl_ros.errors import MAX_MESSAGE, BagError, ConfigError, WorldError

MEMORY_CAP = 1536 * 2 ** 20
"""Address space of every subprocess here (numba and pyarrow load within ~1 GB)."""
TIMEOUT = 120
"""Seconds per subprocess: ~4 s of imports on a loaded machine; a runaway is killed."""


def _cap_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def ccrl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', *args], capture_output=True,
                          text=True, timeout=TIMEOUT, preexec_fn=_cap_memory)


def refused(out: subprocess.CompletedProcess, *needles: str) -> str:
    """The one error line of a refused command, checked to contain ``needles``."""
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert len(lines) == 1, out.stderr[-2000:]
    line = lines[0]
    assert len(line) <= MAX_MESSAGE + 40 and 'Traceback' not in line, line[:2000]
    for needle in needles:
        assert needle in line, line
    return line


def bomb(levels: int = 9, name: str = 'a') -> str:
    """A billion-laughs YAML prefix: anchor ``{name}{levels}`` expands to 10^(levels+1) items."""
    text = f'{name}0: &{name}0 [x, x, x, x, x, x, x, x, x, x]\n'
    for i in range(1, levels + 1):
        text += f'{name}{i}: &{name}{i} [' + ', '.join([f'*{name}{i - 1}'] * 10) + ']\n'
    return text


def nested_list(depth: int) -> str:
    return '[' * depth + '1' + ']' * depth


def nested_mapping(depth: int) -> str:
    return '{a: ' * depth + '1' + '}' * depth


# --- the rows of the issue -------------------------------------------------------------------

def test_a_tau_below_the_computable_range_is_refused(tmp_path) -> None:
    """Row 1: tau 5e-324 made 1/tau inf and the softmax NaN (exit 0, an advisor answering
    garbage); now [1e-06, 1000] is the range, in ccrl run and in sweeps."""
    refused(ccrl('run', '--tau', '5e-324'), 'advisor.tau: got 5e-324, allowed a number in '
            '[1e-06, 1000]')
    sweep = tmp_path / 'sweep.yaml'
    sweep.write_text('methods: [ccrl]\ntau: [0.01, 4.9e-324]\n')
    refused(ccrl('sweep', str(sweep), '--dry-run'), 'tau[1]: got 5e-324', '[1e-06, 1000]')


@pytest.mark.parametrize('seeds,needle', [
    ('0', 'seeds: got 0, allowed an integer in [1, 10000000]'),
    ('-3', 'seeds: got -3, allowed an integer in [1, 10000000]'),
    ('100000000', 'seeds: got 100000000, allowed an integer in [1, 10000000]'),
])
def test_seed_counts_outside_the_range_are_one_line(seeds: str, needle: str) -> None:
    """Rows 2 and 7: --seeds 0 was a ValueError traceback, --seeds 1e8 built 1e8 configs."""
    refused(ccrl('run', '--seeds', seeds, '--episodes', '10'), needle)


@pytest.mark.parametrize('args,needle', [
    (('--sessions', '0'), 'sessions: got 0, allowed an integer in [1, 10000]'),
    (('--sessions', '100000000'), 'sessions: got 100000000, allowed an integer in [1, 10000]'),
    (('--seed', '-1'), 'seed: got -1, allowed an integer in [0, 9223372036854775807]'),
])
def test_the_demo_has_the_same_bounds(args: tuple[str, ...], needle: str) -> None:
    """The same trap in ``ccrl demo``: 0 sessions was a ValueError traceback, 10^8 ran on."""
    refused(ccrl('demo', '--no-ros', *args), needle)


def test_the_last_seed_must_be_a_seed() -> None:
    refused(ccrl('run', '--seed', str(2 ** 63 - 2), '--seeds', '3'),
            'seeds: seed 9223372036854775806 + seeds 3 - 1 exceeds the largest seed')


@pytest.mark.parametrize('text', [nested_list(5000), 'world: ' + nested_mapping(3000),
                                  '- ' * 3000 + '1'])
def test_deep_nesting_in_a_config_is_one_line(tmp_path, text: str) -> None:
    """Row 3: a list 5000 deep or a mapping 3000 deep was a RecursionError traceback."""
    config = tmp_path / 'deep.yaml'
    config.write_text(text)
    refused(ccrl('run', '--config', str(config)), 'deep.yaml: config: line ',
            f': nested more than {yaml_input.MAX_DEPTH} levels deep')


def test_deep_nesting_in_a_sweep_is_one_line(tmp_path) -> None:
    sweep = tmp_path / 'deep.yaml'
    sweep.write_text('methods: ' + nested_list(3000) + '\n')
    refused(ccrl('sweep', str(sweep), '--dry-run'), 'nested more than 32 levels deep')


def test_a_billion_laughs_config_is_refused_at_once(tmp_path) -> None:
    """Row 4: ``world: *a9`` grew past 2.1 GB in 60 s and its error was the repr of 10^9
    items; now the alias that would expand past the bound is refused, the line is short."""
    config = tmp_path / 'bomb.yaml'
    config.write_text(bomb() + 'world: *a9\n')
    refused(ccrl('run', '--config', str(config)), 'bomb.yaml: config: line 4: aliases expand '
            f'to more than {yaml_input.MAX_ALIAS_VALUES} values')


def test_a_billion_laughs_sweep_is_refused_at_once(tmp_path) -> None:
    """Row 5: 10^8 elements in a sweep's methods took 19.7 s, 1.6 GB and printed an error
    line hundreds of MB long."""
    sweep = tmp_path / 'bomb.yaml'
    sweep.write_text(bomb(7, 'm') + 'methods: *m7\n')
    refused(ccrl('sweep', str(sweep), '--dry-run'), 'aliases expand to more than')


def test_a_bomb_is_refused_in_milliseconds_and_a_few_megabytes() -> None:
    """The bound is checked before a copy is made: the whole refusal allocates < 2 MB
    (measured: 0.17 MB), so it cannot take long either."""
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match='aliases expand to more than'):
            yaml_input.read_yaml_text(bomb() + 'world: *a9\n', 'config')
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2 * 2 ** 20, peak


def test_a_huge_grid_is_refused_by_arithmetic(tmp_path) -> None:
    """Row 6: a grid of 10^12 combinations was listed (2.96 GB at 60 s); now it is counted."""
    values = ', '.join(str(round(0.001 * (i + 1), 3)) for i in range(1000))
    sweep = tmp_path / 'huge.yaml'
    sweep.write_text(f'methods: [combined]\ntau: [{values}]\nlam: [{values}]\n'
                     f'omega: [{values}]\npsi: [{values}]\n')
    refused(ccrl('sweep', str(sweep), '--dry-run'),
            'the grid has 1000000000000 combinations, allowed at most 100000')


def test_too_many_sessions_or_curve_points_are_refused(tmp_path) -> None:
    sweep = tmp_path / 'many.yaml'
    sweep.write_text('methods: [autonomous]\nreplications: 100000\nsessions: 10000000\n')
    refused(ccrl('sweep', str(sweep), '--dry-run'), '1 combinations x 100000 replications x '
            '10000000 sessions = 1000000000000 sessions, allowed at most 1000000000')
    sweep.write_text('methods: [ccrl]\ntau: [0.01, 0.1, 1, 10, 100]\nlam: [0.05, 0.1, 0.2, 0.4]'
                     '\nepisodes: 1000000\n')
    refused(ccrl('sweep', str(sweep), '--dry-run'), '20 combinations x 1000000 episodes = '
            '20000000 learning-curve points, allowed at most 10000000')


def test_a_world_file_past_the_size_cap_is_refused_before_parsing(tmp_path) -> None:
    """Row 8: a world of 10^6 obstacles (18 MB) was still parsing at 60 s and 744 MB."""
    world = tmp_path / 'big.yaml'
    with open(world, 'w') as fh:
        fh.write('name: big\nsize: 64\nstart: [0, 0, 0]\ngoal: [63, 63, 63]\n'
                 'optimal_length: 189\nfield_of_view: {min: [0, 0, 0], max: [63, 63, 63]}\n'
                 'obstacles:\n')
        fh.writelines(f'- [{i % 64}, {i // 64 % 64}, {i // 4096 % 64}]\n'
                      for i in range(1, 10 ** 6))
    assert world.stat().st_size > 14e6
    line = refused(ccrl('run', '--world', str(world)))
    assert line == (f'ccrl run: error: {world}: world: {world.stat().st_size} bytes, more '
                    f'than the {yaml_input.MAX_BYTES} a YAML file may have'), line


def test_duplicate_keys_are_refused_everywhere(tmp_path) -> None:
    """Row 9: ``ccrl run --config`` ran 20 episodes (the last key won); sweeps refused."""
    config = tmp_path / 'dup.yaml'
    config.write_text('episodes: 10\nseed: 1\nepisodes: 20\n')
    refused(ccrl('run', '--config', str(config)),
            'dup.yaml: episodes: duplicate key at line 3 (first at line 1)')
    config.write_text('method:\n  lam: 0.1\n  method: ccrl\n  lam: 0.2\n')
    refused(ccrl('run', '--config', str(config)), 'method.lam: duplicate key at line 4')
    sweep = tmp_path / 'sweep.yaml'
    sweep.write_text('methods: [ccrl]\nlam: 0.1\nlam: 0.2\n')
    refused(ccrl('sweep', str(sweep), '--dry-run'), 'lam: duplicate key at line 3')


@pytest.mark.parametrize('line,needle', [
    ('episodes: 1:30', "episodes: got '1:30' (text: YAML 1.1 reads it as a sexagesimal number"),
    ('seed: 1:30', "seed: got '1:30' (text: YAML 1.1 reads it as a sexagesimal number"),
    ('advisor: {tau: 0x10}', "advisor.tau: got '0x10' (text: YAML 1.1 reads it as a "
     'hexadecimal number'),
    ('episodes: 010', "episodes: got '010' (text: YAML 1.1 reads it as an octal number"),
    ('episodes: 1_000', "episodes: got '1_000' (text: YAML 1.1 reads it as a number with "
     'digit separators'),
    ('method: {convergence_sticky: yes}', "method.convergence_sticky: got 'yes' (YAML 1.1 "
     'reads it as true; write true or false), allowed true or false'),
])
def test_yaml11_numbers_are_refused_not_reinterpreted(tmp_path, line: str, needle: str) -> None:
    """Row 10: ``episodes: 1:30`` ran 90 episodes, ``tau: 0x10`` tau 16."""
    config = tmp_path / 'y11.yaml'
    config.write_text(line + '\n')
    refused(ccrl('run', '--config', str(config)), needle)


def test_a_nul_byte_is_one_line(tmp_path) -> None:
    """Row 11: a NUL byte in a config was a two-line error."""
    config = tmp_path / 'nul.yaml'
    config.write_bytes(b'episodes: 10\nseed: 1\x00\n')
    refused(ccrl('run', '--config', str(config)), 'nul.yaml: config: a NUL byte (U+0000) at '
            'line 2: not YAML text')
    config.write_bytes(b'episodes: 10\nworld: \xff\n')
    refused(ccrl('run', '--config', str(config)), 'not UTF-8 text (byte 20, line 2)')


# --- the same limits in every reader ---------------------------------------------------------

BAD_TEXTS = {
    'bomb': (bomb() + 'x: *a9\n', 'aliases expand to more than'),
    'deep': ('x: ' + nested_list(100) + '\n', 'nested more than 32 levels deep'),
    'duplicate': ('x: 1\nx: 2\n', 'duplicate key at line 2 (first at line 1)'),
    'nul': ('x: 1\x00\n', 'a NUL byte'),
    'merge': ('base: &b {x: 1}\nother: {<<: *b}\n', 'a merge key (<<) is YAML 1.1 only'),
    'tag': ('x: !!python/object/apply:os.system [ls]\n', 'is not supported'),
    'two documents': ('x: 1\n---\nx: 2\n', 'a second YAML document'),
    'recursive': ('x: &r [1, *r]\n', 'alias *r inside its own anchor'),
}


@pytest.mark.parametrize('case', sorted(BAD_TEXTS))
def test_every_reader_has_the_same_limits(tmp_path, case: str) -> None:
    """World files, system files, sweep files, ROS parameter files and bag metadata refuse the
    same inputs with one line (in-process: each is a few milliseconds)."""
    from ccrl_ros.bag.reader import _read_metadata
    from ccrl_ros.core.world import load_world
    from ccrl_ros.engine.sweep import load_sweep
    from ccrl_ros.launcher.system import load_system
    from ccrl_ros.ros_params import check_params_files
    text, needle = BAD_TEXTS[case]
    path = tmp_path / 'input.yaml'
    path.write_text(text)
    for reader, error in ((load_world, WorldError), (load_system, ConfigError),
                          (load_sweep, ConfigError)):
        with pytest.raises(error) as info:
            reader(str(path))
        message = str(info.value)
        assert needle in message and '\n' not in message, (reader, message)
    why = check_params_files(['node', '--ros-args', '--params-file', str(path)])
    assert needle in why and '\n' not in why, why
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text(text)
    with pytest.raises(BagError) as bag_info:
        _read_metadata(bag)
    assert needle in str(bag_info.value) and 'not valid YAML' in str(bag_info.value)


def test_a_parameter_file_rcl_would_read_otherwise_is_refused(tmp_path) -> None:
    """A ROS parameter file is read by ccrl_ros and by rcl, whose parser takes yes/on/y as
    booleans and 010 as octal 8: such a plain scalar would mean two things, so it is refused."""
    from ccrl_ros.ros_params import check_params_files
    path = tmp_path / 'params.yaml'
    for value, needle in (('010', "'010' is an integer (8) to rcl"),
                          ('0x10', "'0x10' is an integer (16) to rcl"),
                          ('on', "'on' is a boolean (True) to rcl"),
                          ('~', "'~' is null in YAML 1.2 but not to rcl")):
        path.write_text(f'/**:\n  ros__parameters:\n    seed: {value}\n')
        why = check_params_files(['node', '--ros-args', '--params-file', str(path)])
        assert why.startswith('--params-file: ') and needle in why, why
    path.write_text("/**:\n  ros__parameters:\n    seed: 10\n    world: 'on'\n"
                    '    method: {omega: .inf, lam: 1e-2}\n')
    assert check_params_files(['node', '--ros-args', '--params-file', str(path)]) == ''


def test_the_packaged_files_read_the_same_as_before() -> None:
    """Every YAML file the package ships reads as PyYAML's safe_load read it (no file relies on
    a YAML 1.1 reading)."""
    import yaml
    from ccrl_ros.resources import config_path
    root = config_path('.')
    files = [os.path.join(d, f) for d, _, names in os.walk(root) for f in names
             if f.endswith('.yaml')]
    assert len(files) >= 10
    for path in files:
        with open(path, encoding='utf-8') as fh:
            assert yaml_input.read_yaml(path, 'file') == yaml.safe_load(fh), path


def test_error_text_is_cut() -> None:
    err = ConfigError('x', 'y' * 10 ** 6, 'f.yaml')
    assert len(str(err)) <= MAX_MESSAGE and str(err).endswith('(cut)')
    assert str(ConfigError('x', 'two\nlines\x1b[31m')) == r'x: two lines\x1b[31m'


# --- batches: memory that does not grow with the count ---------------------------------------

def test_many_seeds_run_in_batches_printing_the_rows_of_one(monkeypatch, capsys) -> None:
    """``ccrl run --seeds N`` runs batches of at most BATCH_CELLS session-episodes, printing
    each as it ends: the rows are those of one batch."""
    from ccrl_ros import cli
    from ccrl_ros.engine import single
    argv = ['run', '--seeds', '7', '--episodes', '15', '--engine', 'reference']
    assert cli.main(argv) == 0
    whole = capsys.readouterr().out
    sizes: list[int] = []
    real = single.run_batch
    monkeypatch.setattr(single, 'sessions_per_batch', lambda episodes, preferred: 3)

    def counted(cfgs, engine):
        sizes.append(len(cfgs))
        return real(cfgs, engine=engine)
    monkeypatch.setattr(single, 'run_batch', counted)
    assert cli.main(argv) == 0
    assert capsys.readouterr().out == whole and len(whole.splitlines()) == 9
    assert sizes == [3, 3, 1]


def test_batches_shrink_for_long_sessions(tmp_path) -> None:
    from ccrl_ros.engine.sweep import BATCH_CELLS, load_sweep, run_sweep, sessions_per_batch
    from ccrl_ros.resources import config_path
    assert sessions_per_batch(200, 4096) == 4096  # the paper's sessions: unchanged
    assert sessions_per_batch(10 ** 6, 4096) == BATCH_CELLS // 10 ** 6 == 8
    assert sessions_per_batch(10 ** 9, 4096) == 1
    plan = load_sweep(config_path('sweeps/tiny.yaml'))
    with pytest.raises(ConfigError, match=r'chunk: got 10000000, allowed an integer in '
                       rf'\[1, {BATCH_CELLS // plan.episodes}\]'):
        run_sweep(plan, str(tmp_path / 'out'), chunk=10 ** 7, progress=False)
