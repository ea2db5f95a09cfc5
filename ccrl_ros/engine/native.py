"""The fast engine's C kernel (``lean.c``): compiled at first use, cached, loaded by ctypes.

``lean.c`` ships as package data beside this module. :func:`library` writes the kernels'
column numbers and codes as ``#define`` lines in front of it, compiles that with ``$CC``
(default ``gcc``) ``-O3 -march=native -shared -fPIC`` into a cache directory
(``$CCRL_CACHE_DIR``, else ``$XDG_CACHE_HOME/ccrl_ros``, else ``~/.cache/ccrl_ros``) under a
name keyed by the SHA-256 of the source, the compiler's version and the CPU's flags, written
atomically (a temporary file, then a rename: two processes may compile at once), and loads it.
:func:`run_group` fills a :class:`Batch` from a group's arrays and runs its chunks in Python
threads (ctypes releases the GIL). No compiler: one :class:`ConfigError` line.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np

from ccrl_ros.errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover - annotations only; the kernels (numba) load in defines()
    from ccrl_ros.engine import kernels as K

SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'lean.c')
"""The C kernel's source (package data)."""
FLAGS = ('-O3', '-march=native', '-shared', '-fPIC', '-std=c11')
"""The compiler's flags (no -ffast-math: the kernel's own exp and sums are written out)."""

_P = ctypes.c_void_p
_I = ctypes.c_int64


class Batch(ctypes.Structure):
    """lean.c's ``Batch``: one group's arrays (pointers) and sizes, in the C field order."""

    _fields_ = [('nxt', _P), ('flags', _P), ('rew_event', _P), ('in_view', _P),
                ('n_cells', _I), ('start', _I), ('max_steps', _I),
                ('cum', _P), ('last', _P),
                ('n_groups', _I), ('n_episodes', _I), ('n_ipar', _I), ('n_fpar', _I),
                ('n_temps', _I),
                ('rows', _P), ('inv_temps', _P), ('ipar', _P), ('fpar', _P),
                ('lkey', _P), ('akey', _P), ('qkey', _P),
                ('out_episodes', _I), ('hb_width', _I), ('aml_width', _I), ('keep_q', _I),
                ('out_steps', _P), ('out_reached', _P), ('out_mode', _P), ('out_helped', _P),
                ('out_requests', _P), ('out_unavailable', _P), ('out_ml', _P),
                ('out_rejected', _P), ('out_converged', _P), ('out_greedy', _P),
                ('out_q', _P), ('out_helped_by', _P), ('out_advisor_ml', _P),
                ('bug', _I)]


def defines(bug_codes: dict[str, int]) -> str:
    """The ``#define`` lines lean.c reads: kernels.py's columns and codes, the modes, the
    event, the RNG's constants and the planted bugs' codes (``bug_codes``, fast.BUGS)."""
    from ccrl_ros.core import rng, selftests
    from ccrl_ros.core.world import EVENT_GOAL
    from ccrl_ros.engine import kernels as K
    values: dict[str, object] = {}
    for name in ('I_ASK', 'I_K', 'I_WARMUP_GUIDED', 'I_CONVERGENCE', 'I_STICKY',
                 'I_MISLEAD_NEEDS_HELP', 'I_FAILED_STEPS', 'I_LIMITED', 'I_TAU', 'I_BETA',
                 'I_TRUST', 'I_PROBE', 'I_QINIT', 'I_MISLEAD_RUN', 'I_MISLEAD_GE', 'I_TESTS',
                 'F_LAM', 'F_OMEGA', 'F_PSI', 'F_ALPHA', 'F_GAMMA', 'F_TRUST_A', 'F_TRUST_B',
                 'F_FORGET', 'F_TRUST_THR', 'F_QSCALE', 'C_OFF', 'C_LITERAL', 'I_RULE',
                 'I_ARULE', 'I_TRIED', 'RULE_Q', 'RULE_SARSA', 'RULE_NONE',
                 'QI_OPTIMISTIC', 'QI_PESSIMISTIC', 'QI_NOISE', 'ASK_NEVER', 'ASK_ALWAYS',
                 'ASK_UNSURE', 'FLAG_TERMINAL', 'FLAG_NO_BOOTSTRAP', 'FLAG_EVENT_SHIFT'):
        values[name] = int(getattr(K, name))
    for name in ('MODE_AUTONOMOUS', 'MODE_GUIDED', 'MODE_REJECTED', 'MODE_CONVERGED',
                 'MODE_WARMUP'):
        values[name] = int(getattr(selftests, name))
    values['EVENT_GOAL'] = int(EVENT_GOAL)
    values['STEP_BITS'] = int(rng.STEP_BITS)
    values['GOLDEN'] = f'UINT64_C({rng.GOLDEN:#x})'
    values['MIX1'] = f'UINT64_C({rng.MIX1:#x})'
    values['MIX2'] = f'UINT64_C({rng.MIX2:#x})'
    values['UNIT'] = float(rng.UNIT).hex()
    for name, code in bug_codes.items():
        values[f'BUG_{name.upper()}'] = int(code)
    return ''.join(f'#define CCRL_{k} {v}\n' for k, v in values.items())


def cache_dir() -> str:
    """Where compiled kernels are kept: $CCRL_CACHE_DIR, $XDG_CACHE_HOME/ccrl_ros or
    ~/.cache/ccrl_ros."""
    if os.environ.get('CCRL_CACHE_DIR'):
        return os.environ['CCRL_CACHE_DIR']
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return os.path.join(base, 'ccrl_ros')


def compiler() -> list[str]:
    """The C compiler's command ($CC, default gcc), or a ConfigError if it is not found."""
    cc = shlex.split(os.environ.get('CC', '') or 'gcc')
    if not cc or shutil.which(cc[0]) is None:
        raise ConfigError('engine', f'--engine fast needs a C compiler (gcc, or $CC) and '
                          f'{" ".join(cc) or "gcc"!r} is not on PATH; --engine numba is the '
                          'exact engine and needs none')
    return cc


def _cpu_flags() -> str:
    """The CPU's model and feature flags (-march=native compiles for them)."""
    try:
        with open('/proc/cpuinfo', encoding='utf-8', errors='replace') as f:
            lines = [ln for ln in f if ln.startswith(('model name', 'flags'))]
        return ''.join(sorted(set(lines)))
    except OSError:
        import platform
        return platform.machine() + platform.processor()


def _compile(cc: list[str], text: str, target: str) -> None:
    """Compile ``text`` into the shared library ``target`` (through a temporary file in its
    directory, then a rename)."""
    folder = os.path.dirname(target)
    try:
        os.makedirs(folder, exist_ok=True)
        fd, src = tempfile.mkstemp(suffix='.c', dir=folder)
    except OSError as err:
        raise ConfigError('engine', f'--engine fast cannot keep its compiled kernel in '
                          f'{folder} ({err.strerror}); set CCRL_CACHE_DIR to a writable '
                          'directory, or use --engine numba (the exact engine)') from None
    tmp = src[:-2] + '.so'
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            f.write(text)
        proc = subprocess.run(cc + list(FLAGS) + ['-o', tmp, src, '-lm'],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ['no message'])[0]
            raise ConfigError('engine', f'--engine fast: {cc[0]} could not compile lean.c '
                              f'({first}); --engine numba is the exact engine')
        os.replace(tmp, target)
    finally:
        for path in (src, tmp):
            if os.path.exists(path):
                os.remove(path)


_lock = threading.Lock()
_loaded: dict[str, ctypes.CDLL] = {}
_by_setting: dict[tuple, ctypes.CDLL] = {}


def library(bug_codes: dict[str, int]) -> ctypes.CDLL:
    """The compiled kernel (compiled on first use per source, compiler and CPU; found again
    without a subprocess while $CC, $PATH, the flags and the cache directory stay)."""
    setting = (os.environ.get('CC', ''), os.environ.get('PATH', ''), FLAGS, cache_dir(),
               tuple(sorted(bug_codes.items())))
    with _lock:
        known = _by_setting.get(setting)
    if known is not None:
        return known
    cc = compiler()
    with open(SOURCE, encoding='utf-8') as f:
        text = defines(bug_codes) + f.read()
    try:
        version = subprocess.run(cc + ['--version'], capture_output=True, text=True,
                                 check=False).stdout.splitlines()[:1]
    except OSError as err:
        raise ConfigError('engine', f'--engine fast needs a C compiler: {cc[0]} did not run '
                          f'({err.strerror}); --engine numba is the exact engine') from None
    key = hashlib.sha256('\0'.join([text, ' '.join(cc + list(FLAGS)), ''.join(version),
                                    _cpu_flags()]).encode()).hexdigest()[:24]
    target = os.path.join(cache_dir(), f'lean-{key}.so')
    with _lock:
        if target not in _loaded:
            if not os.path.exists(target):
                _compile(cc, text, target)
            lib = ctypes.CDLL(target)
            lib.ccrl_run_lean.argtypes = [ctypes.POINTER(Batch), _I, _I, _I]
            lib.ccrl_run_lean.restype = ctypes.c_int
            _loaded[target] = lib
        _by_setting[setting] = _loaded[target]
        return _loaded[target]


def _ptr(a: np.ndarray, dtype: 'type[np.generic]', name: str) -> int:
    """The address of ``a``'s data, checked to be C-contiguous with the given dtype (the C
    kernel reads and writes it as such)."""
    if a.dtype != np.dtype(dtype) or not a.flags['C_CONTIGUOUS']:
        raise ValueError(f'fast engine: {name} must be C-contiguous {np.dtype(dtype)}, '
                         f'got {a.dtype}')
    return a.ctypes.data


def run_group(lib: ctypes.CDLL, n_threads: int, lanes: int, n_episodes: int, keep_q: bool,
              bug: int, world: K.WorldArrays, cum: np.ndarray, last: np.ndarray,
              sess: K.SessionArrays, out: K.OutArrays) -> None:
    """Run the lean sessions ``sess`` of one compiled world in ``n_threads`` chunks (chunk c:
    positions c, c + n_threads, ...), ``lanes`` interleaved per chunk."""
    b = Batch()  # addresses of arrays that the caller's references keep alive through the call
    b.nxt = _ptr(world.nxt, np.int32, 'nxt')
    b.flags = _ptr(world.flags, np.uint8, 'flags')
    b.rew_event = _ptr(world.rew_event, np.float64, 'rew_event')
    b.in_view = _ptr(world.in_view, np.bool_, 'in_view')
    b.n_cells, b.start, b.max_steps = world.nxt.shape[0], int(world.start), int(world.max_steps)
    b.cum, b.last = _ptr(cum, np.float64, 'cum'), _ptr(last, np.int64, 'last')
    b.n_groups, b.n_episodes = sess.rows.shape[0], n_episodes
    b.n_ipar, b.n_fpar = sess.ipar.shape[1], sess.fpar.shape[1]
    b.n_temps = sess.inv_temps.shape[1]
    fields: list[tuple[str, type[np.generic]]] = [
        ('rows', np.int64), ('inv_temps', np.float64), ('ipar', np.int64),
        ('fpar', np.float64), ('lkey', np.uint64), ('akey', np.uint64), ('qkey', np.uint64)]
    for name, dtype in fields:
        setattr(b, name, _ptr(getattr(sess, name), dtype, name))
    b.out_episodes = out.steps.shape[1]
    b.hb_width, b.aml_width = out.helped_by.shape[2], out.advisor_ml.shape[1]
    b.keep_q = int(keep_q)
    outs: list[tuple[str, type[np.generic]]] = [
        ('steps', np.int32), ('reached', np.bool_), ('mode', np.int8), ('helped', np.int32),
        ('requests', np.int32), ('unavailable', np.int32), ('ml', np.int32),
        ('rejected', np.int32), ('converged', np.int32), ('greedy', np.int32),
        ('q', np.float64), ('helped_by', np.int32), ('advisor_ml', np.int32)]
    for name, dtype in outs:
        setattr(b, 'out_' + name, _ptr(getattr(out, name), dtype, 'out.' + name))
    b.bug = bug
    ref = ctypes.byref(b)
    n_chunks = max(1, n_threads)

    def chunk(c: int) -> int:
        return int(lib.ccrl_run_lean(ref, c, n_chunks, lanes))

    if n_chunks == 1:
        codes = [chunk(0)]
    else:
        with ThreadPoolExecutor(max_workers=n_chunks) as pool:
            codes = list(pool.map(chunk, range(n_chunks)))
    if any(code != 0 for code in codes):
        raise MemoryError('fast engine: the C kernel could not allocate its working memory')


__all__ = ['library', 'run_group', 'compiler', 'cache_dir', 'SOURCE']
