"""Imports point down: every module's imports (function-level ones, and modules named to
importlib, too) against the layers of docs/architecture.md and the order of analysis' wings; no
pure module imports rclpy or a ROS message package; no modules import each other in a circle;
no import by a name the check cannot read."""
from __future__ import annotations

import ast
import os
import re
import subprocess
import sys

import ccrl_ros

PACKAGE = os.path.dirname(os.path.abspath(ccrl_ros.__file__))

BASE = ('ccrl_ros', 'ccrl_ros.errors', 'ccrl_ros.yaml_input', 'ccrl_ros.fields',
        'ccrl_ros.resources', 'ccrl_ros.paper', 'ccrl_ros.dds', 'ccrl_ros.procwatch',
        'ccrl_ros.exit_timer',
        'ccrl_ros.ros_params', 'ccrl_ros.ros_available', 'ccrl_ros.config',
        'ccrl_ros.records', 'ccrl_ros.records.methods', 'ccrl_ros.records.advisor_models',
        'ccrl_ros.folder_lock')
"""Layer 0: modules that every layer may import (they import only each other)."""
LAYERS: tuple[tuple[str, ...], ...] = (
    ('core',),
    ('protocol', 'bag'),
    ('engine', 'nodes', 'gym_env', 'launch_plan'),
    ('analysis',),
    ('studies', 'fit', 'launcher'),
    ('demo', 'ros_entry'),
    ('cli',),
)
"""Layers 1.. by group (the first name under ccrl_ros): a module may import its own group and
the layers below its own; groups of one layer do not import each other."""
ANALYSIS_WINGS = ('sweeps', 'advisor', 'runs', 'study')
"""The wings of ``analysis`` (its sub-packages), in order: a wing imports only itself and the
wings before it."""
DYNAMIC_IMPORTS = ('import_module', 'find_spec', '__import__', 'run_module', 'resolve_name')
"""Calls that import a module by its name (importlib's, runpy's, pkgutil's, under any name they
are imported as): in a module that makes one, every string that is a ccrl_ros module's name
(or an f-string beginning with one, or ``module:attribute``) counts as an import of it, and a
name given as a string of a ROS package imports ROS (``find_spec`` only looks one up)."""
OPAQUE_IMPORTS = {
    'ccrl_ros.nodes.recorder': "the message package of a recorded topic's type (pkg.msg): a "
                               'ROS package, never a ccrl_ros module',
    'ccrl_ros.launcher.sessions': "find_spec of the recorder node's module, named in "
                                  "launcher/system.py's NODE_MODULES: is it installed",
}
"""The modules that import by a name the check cannot read (built at run time), and what they
load; any other such call fails the check (name the module in a string instead)."""
_MODULE_NAME = re.compile(r'ccrl_ros(\.\w+)*\.?')
ROS_GROUPS = ('nodes', 'launcher')
"""The only groups that may import rclpy and the ROS message packages."""
ARGPARSE_GROUPS = ('cli',)
"""The only group that may import argparse: the command line, one file per verb (the library
modules take plain values; the nodes read their own ``--help`` and ``--ros-args`` in
nodes/common.py without argparse)."""


def layer_of(module: str) -> tuple[int, str]:
    """(layer, group) of a ccrl_ros module."""
    if module in BASE:
        return 0, 'base'
    group = module.split('.')[1]
    for rank, groups in enumerate(LAYERS, start=1):
        if group in groups:
            return rank, group
    raise AssertionError(f'{module}: in no layer of test_layering.LAYERS (add it)')


def is_ros(name: str) -> bool:
    top = name.split('.')[0]
    return (top in ('rclpy', 'rosidl_runtime_py', 'launch', 'launch_ros', 'rcl_interfaces',
                    'ament_index_python', 'rosbag2_py')
            or top.endswith('_msgs') or top.endswith('_srvs'))


def imports(module: str, source: str, is_package: bool) -> list[str]:
    """Every module ``source`` imports, anywhere in it (absolute names), importlib's too."""
    out = []
    tree = ast.parse(source)
    out += _named_to_importlib(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = module.split('.')
                base = parts[:len(parts) - node.level + (1 if is_package else 0)]
                name = '.'.join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ''
            # ``from ccrl_ros.records import methods`` imports the module ccrl_ros.records.methods.
            out += [f'{name}.{a.name}' if name.startswith('ccrl_ros') else name
                    for a in node.names]
    return out


def dynamic_calls(tree: ast.AST) -> list[tuple[str, ast.Call]]:
    """(function, call) of every call of DYNAMIC_IMPORTS in ``tree``, by attribute
    (``importlib.import_module``) or by a name imported from its module, under any alias
    (``from importlib import import_module as load``)."""
    aliases = {a.asname or a.name: a.name for n in ast.walk(tree)
               if isinstance(n, ast.ImportFrom) for a in n.names if a.name in DYNAMIC_IMPORTS}
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else \
            aliases.get(f.id, f.id) if isinstance(f, ast.Name) else ''
        if name in DYNAMIC_IMPORTS:
            out.append((name, node))
    return out


def _name_argument(call: ast.Call) -> ast.expr | None:
    """The module-name argument of an import call (its first, or ``name=``)."""
    if call.args:
        return call.args[0]
    return next((k.value for k in call.keywords if k.arg == 'name'), None)


def _readable(arg: ast.expr | None) -> bool:
    """The name is a string the check reads: an absolute constant, an f-string beginning with
    one, or a variable (whose strings are the module's own constants)."""
    if isinstance(arg, ast.JoinedStr):
        return bool(arg.values) and isinstance(arg.values[0], ast.Constant)
    if isinstance(arg, ast.Constant):
        return isinstance(arg.value, str) and not arg.value.startswith('.')
    return isinstance(arg, (ast.Name, ast.Attribute))


def opaque_imports(sources: dict[str, tuple[str, bool]]) -> list[str]:
    """Every module outside OPAQUE_IMPORTS that imports by a name the check cannot read
    (concatenated, joined, relative to a package, looked up in a mapping)."""
    return [f'{module} line {call.lineno}: {function} of a name the layering check cannot '
            'read (give the module its name in a string)'
            for module, (source, _p) in sorted(sources.items()) if module not in OPAQUE_IMPORTS
            for function, call in dynamic_calls(ast.parse(source))
            if not _readable(_name_argument(call))]


def _named_to_importlib(tree: ast.AST) -> list[str]:
    """The ccrl_ros modules named in strings of a module that imports by name (DYNAMIC_IMPORTS):
    ``COMMANDS = (('run', 'ccrl_ros.engine.single'), ...)``, ``f'ccrl_ros.nodes.{name}'``,
    ``'ccrl_ros.studies.sweep:main'``; and the ROS packages it imports by a string."""
    calls = dynamic_calls(tree)
    if not calls:
        return []
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr) and node.values and \
                isinstance(node.values[0], ast.Constant):
            node = node.values[0]
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            name = node.value.partition(':')[0]
            if _MODULE_NAME.fullmatch(name):
                out.append(name.rstrip('.'))
    for function, call in calls:
        arg = _name_argument(call)
        if function != 'find_spec' and isinstance(arg, ast.Constant) and \
                isinstance(arg.value, str) and is_ros(arg.value):
            out.append(arg.value)
    return list(dict.fromkeys(out))    # an f-string's first part is also walked on its own


def _resolve(name: str, known: set[str]) -> str | None:
    """The ccrl_ros module ``name`` names (a module, or a name inside one)."""
    while name and name not in known:
        name = name.rpartition('.')[0]
    return name or None


def violations(sources: dict[str, tuple[str, bool]]) -> list[str]:
    """module -> (source, is_package): every import that points up or sideways, and every
    ROS import outside ROS_GROUPS."""
    known = set(sources)
    bad = []
    for module, (source, is_package) in sorted(sources.items()):
        rank, group = layer_of(module)
        for name in imports(module, source, is_package):
            if is_ros(name):
                if group not in ROS_GROUPS:
                    bad.append(f'{module} imports {name}: a pure module imports ROS')
                continue
            if not name.startswith('ccrl_ros'):
                continue
            target = _resolve(name, known)
            if target is None:
                continue
            their_rank, their_group = layer_of(target)
            if their_group != group and their_rank >= rank:
                bad.append(f'{module} (layer {rank}, {group}) imports {target} '
                           f'(layer {their_rank}, {their_group})')
            elif group == their_group == 'analysis' and wing_of(target) > wing_of(module):
                bad.append(f'{module} (wing {wing_of(module)}) imports {target} '
                           f'(wing {wing_of(target)}): a wing imports only the wings before it')
    return bad


def wing_of(module: str) -> int:
    """The rank of an analysis module's wing in ANALYSIS_WINGS (-1: the analysis package)."""
    parts = module.split('.')
    if len(parts) < 3:
        return -1
    assert parts[2] in ANALYSIS_WINGS, f'{module}: in no wing of ANALYSIS_WINGS (add it)'
    return ANALYSIS_WINGS.index(parts[2])


def cycles(sources: dict[str, tuple[str, bool]]) -> list[frozenset[str]]:
    """Every set of modules that import each other in a circle (strongly connected components
    of the import graph, every import counted: function-level, type-checking, importlib)."""
    known = set(sources)
    graph = {m: {t for n in imports(m, s, p) if n.startswith('ccrl_ros')
                 for t in [_resolve(n, known)] if t is not None and t != m}
             for m, (s, p) in sources.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out = []

    def visit(v: str) -> None:     # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp: set[str] = set()
            while not comp or v not in comp:
                comp.add(stack.pop())
            if len(comp) > 1:
                out.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def package_sources() -> dict[str, tuple[str, bool]]:
    out = {}
    for folder, _, files in os.walk(PACKAGE):
        for name in files:
            if not name.endswith('.py'):
                continue
            path = os.path.join(folder, name)
            rel = os.path.relpath(path, os.path.dirname(PACKAGE))[:-3].replace(os.sep, '.')
            is_package = name == '__init__.py'
            module = rel[:-len('.__init__')] if is_package else rel
            with open(path, encoding='utf-8') as fh:
                out[module] = (fh.read(), is_package)
    return out


def test_imports_point_down_and_pure_modules_import_no_ros() -> None:
    assert violations(package_sources()) == []


def test_no_modules_import_each_other_in_a_circle() -> None:
    found = cycles(package_sources())
    assert [sorted(c) for c in found] == []


def test_the_check_sees_circles_in_a_group_and_importlib_arrows() -> None:
    sources = package_sources()
    sources['ccrl_ros.analysis.runs.a'] = ('def f():\n    from . import b\n', False)
    sources['ccrl_ros.analysis.runs.b'] = (
        'from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
        '    from ccrl_ros.analysis.runs.a import X\n', False)
    sources['ccrl_ros.core.dyn'] = (
        'import importlib\nNAMES = ("ccrl_ros.studies.sweep",)\n'
        'def f(n):\n    return importlib.import_module(f"ccrl_ros.nodes.{n}")\n', False)
    sources['ccrl_ros.analysis.sweeps.up'] = ('from ccrl_ros.analysis.study import study_data\n',
                                              False)
    assert frozenset({'ccrl_ros.analysis.runs.a', 'ccrl_ros.analysis.runs.b'}) in \
        cycles(sources)
    assert violations(sources) == [
        'ccrl_ros.analysis.sweeps.up (wing 0) imports ccrl_ros.analysis.study.study_data '
        '(wing 3): a wing imports only the wings before it',
        'ccrl_ros.core.dyn (layer 1, core) imports ccrl_ros.studies.sweep (layer 5, studies)',
        'ccrl_ros.core.dyn (layer 1, core) imports ccrl_ros.nodes (layer 3, nodes)',
    ]


def test_every_import_by_name_is_one_the_check_reads() -> None:
    sources = package_sources()
    assert opaque_imports(sources) == []
    for module in OPAQUE_IMPORTS:     # each entry still stands for such a call
        source, _p = sources[module]
        assert any(not _readable(_name_argument(c)) for _f, c in
                   dynamic_calls(ast.parse(source))), f'{module}: not opaque any more'


def test_the_check_sees_imports_by_name_under_other_names_and_refuses_unreadable_ones(
        ) -> None:
    sources = package_sources()
    sources['ccrl_ros.core.alias'] = (
        'from importlib import import_module as load\n'
        'def f():\n    return load("ccrl_ros.studies.sweep")\n', False)
    sources['ccrl_ros.core.runner'] = (
        'import pkgutil, runpy\ndef f():\n    runpy.run_module("ccrl_ros.launcher.system")\n'
        '    return pkgutil.resolve_name("ccrl_ros.fit.search:run")\n', False)
    sources['ccrl_ros.engine.rosbyname'] = (
        'import importlib\ndef f():\n    return importlib.import_module("rclpy.node")\n',
        False)
    sources['ccrl_ros.core.glued'] = (
        'import importlib\ndef f(n):\n    importlib.import_module("ccrl_ros" + ".studies")\n'
        '    importlib.import_module(".sweep", "ccrl_ros.studies")\n'
        '    return importlib.import_module(f"{n}.x")\n', False)
    assert violations(sources) == [
        'ccrl_ros.core.alias (layer 1, core) imports ccrl_ros.studies.sweep (layer 5, studies)',
        'ccrl_ros.core.glued (layer 1, core) imports ccrl_ros.studies (layer 5, studies)',
        'ccrl_ros.core.runner (layer 1, core) imports ccrl_ros.launcher.system '
        '(layer 5, launcher)',
        'ccrl_ros.core.runner (layer 1, core) imports ccrl_ros.fit.search (layer 5, fit)',
        'ccrl_ros.engine.rosbyname imports rclpy.node: a pure module imports ROS',
    ]
    assert opaque_imports(sources) == [
        f'ccrl_ros.core.glued line {n}: import_module of a name the layering check cannot '
        'read (give the module its name in a string)' for n in (3, 4, 5)]


def test_the_check_sees_upward_sideways_function_level_and_ros_imports() -> None:
    sources = package_sources()
    sources['ccrl_ros.engine.bad'] = (
        'def f():\n    from ccrl_ros.analysis.sweeps import tables\n', False)
    sources['ccrl_ros.nodes.bad'] = ('from ..engine import batch\n', False)
    sources['ccrl_ros.core.bad'] = ('import rclpy\nfrom std_msgs.msg import String\n', False)
    sources['ccrl_ros.analysis.sweeps.ok'] = ('from ccrl_ros.engine import batch\n'
                                              'from . import measures\n', False)
    assert violations(sources) == [
        'ccrl_ros.core.bad imports rclpy: a pure module imports ROS',
        'ccrl_ros.core.bad imports std_msgs.msg: a pure module imports ROS',
        'ccrl_ros.engine.bad (layer 3, engine) imports ccrl_ros.analysis.sweeps.tables '
        '(layer 4, analysis)',
        'ccrl_ros.nodes.bad (layer 3, nodes) imports ccrl_ros.engine.batch (layer 3, engine)',
    ]


def argparse_imports(sources: dict[str, tuple[str, bool]]) -> list[str]:
    """Every module outside ARGPARSE_GROUPS that imports argparse (anywhere in it)."""
    return [f'{module} imports argparse: only cli/ parses a command line'
            for module, (source, is_package) in sorted(sources.items())
            if layer_of(module)[1] not in ARGPARSE_GROUPS
            and any(n.split('.')[0] == 'argparse' for n in imports(module, source, is_package))]


def test_only_the_command_line_imports_argparse() -> None:
    assert argparse_imports(package_sources()) == []


def test_the_check_sees_argparse_in_a_library_module() -> None:
    sources = package_sources()
    sources['ccrl_ros.engine.bad'] = ('def f():\n    from argparse import Namespace\n', False)
    sources['ccrl_ros.studies.bad'] = ('import argparse as ap\n', False)
    sources['ccrl_ros.cli.fine'] = ('import argparse\n', False)
    assert argparse_imports(sources) == [
        'ccrl_ros.engine.bad imports argparse: only cli/ parses a command line',
        'ccrl_ros.studies.bad imports argparse: only cli/ parses a command line']


def test_the_verb_list_is_what_ccrl_help_lists_and_holds_every_verb_file() -> None:
    from ccrl_ros import cli
    done = subprocess.run([sys.executable, '-m', 'ccrl_ros.cli', '--help'], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    listed = re.findall(r'^ {4}(\S+)', done.stdout, re.M)
    assert listed == [verb.NAME for verb in cli.VERBS] and len(listed) >= 11, done.stdout
    sources = package_sources()
    verb_files = sorted(m for m, (src, _p) in sources.items()
                        if m.startswith('ccrl_ros.cli.') and re.search(r'^NAME = ', src, re.M))
    assert verb_files == sorted(verb.__name__ for verb in cli.VERBS)
    for verb in cli.VERBS:
        assert verb.HELP and callable(verb.add_arguments) and callable(verb.run_cli), verb


def test_ccrl_help_loads_the_verbs_and_no_library_module() -> None:
    """The verb files import the library only inside their functions: ``ccrl --help`` costs
    the verbs' files and the base, no numpy."""
    code = ('import sys\nfrom ccrl_ros import cli\ncli.build_parser("")\n'
            'print(" ".join(sorted(m for m in sys.modules if m.startswith(("ccrl_ros", '
            '"numpy")))))\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, check=True)
    loaded = done.stdout.split()
    from ccrl_ros import cli
    assert sorted(loaded) == sorted({'ccrl_ros', 'ccrl_ros.cli', 'ccrl_ros.errors'}
                                    | {verb.__name__ for verb in cli.VERBS}), loaded


def test_every_node_executable_imports_its_node_by_statement() -> None:
    """setup.py's NODES are ros_entry's functions, each importing ccrl_ros.nodes.<name>."""
    with open(os.path.join(os.path.dirname(PACKAGE), 'setup.py'), encoding='utf-8') as fh:
        tree = ast.parse(fh.read())
    nodes = next(ast.literal_eval(n.value) for n in ast.walk(tree) if isinstance(n, ast.Assign)
                 and any(getattr(t, 'id', '') == 'NODES' for t in n.targets))
    source, _ = package_sources()['ccrl_ros.ros_entry']
    entry = ast.parse(source)
    functions = {f.name: f for f in entry.body if isinstance(f, ast.FunctionDef)
                 and not f.name.startswith('_')}
    assert sorted(functions) == sorted(nodes)
    assert not _named_to_importlib(entry)     # no import by name left
    for name, function in functions.items():
        assert imports('ccrl_ros.ros_entry', ast.unparse(function), False) == [
            f'ccrl_ros.nodes.{name}'], name


MOVED_FORMS = {'ccrl_ros.studies.sweep': 'ccrl sweep', 'ccrl_ros.studies.reproduction':
               'ccrl reproduction', 'ccrl_ros.analysis.sweeps.tables': 'ccrl tables',
               'ccrl_ros.studies.beyond': 'python -m ccrl_ros.cli.beyond',
               'ccrl_ros.engine.calibrate': 'python -m ccrl_ros.cli.calibrate',
               'ccrl_ros.analysis.sweeps.plots': 'python -m ccrl_ros.cli.plots',
               'ccrl_ros.analysis.runs.browser': 'python -m ccrl_ros.cli.browser'}
"""The ``python -m`` forms of library modules before their command lines moved to cli/."""


def test_an_old_python_m_form_says_where_its_command_moved() -> None:
    for module, now in MOVED_FORMS.items():
        done = subprocess.run([sys.executable, '-m', module, '--help'], capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 1 and done.stdout == '', (module, done)
        assert done.stderr.startswith(f'python -m {module} is now {now}'), done.stderr
        assert done.stderr.count('\n') == 1, done.stderr
