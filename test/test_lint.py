"""The tooling checks what it claims: every ``noqa`` names a rule the linter runs, the linter
and the type checker `make test` runs are the pinned ones of the test extra, and the docs name
no paths of a development machine."""
from __future__ import annotations

import json
import re
import subprocess
import tokenize
from pathlib import Path
from typing import Iterator

import pytest

from conftest import PYTHON, REPO

tomllib = pytest.importorskip('tomllib')  # Python >= 3.11

LINTED = ('ccrl_ros', 'test', 'benchmarks', 'launch', 'setup.py')
NOQA = re.compile(r'#\s*(?:ruff:\s*)?noqa\b(:?)\s*([A-Z0-9, ]*)', re.IGNORECASE)


def sources() -> list[Path]:
    out: list[Path] = []
    for name in LINTED:
        path = Path(REPO) / name
        out += sorted(path.rglob('*.py')) if path.is_dir() else [path]
    return out


def comments(paths: list[Path]) -> Iterator[tuple[Path, int, str]]:
    """(file, line, text) of every comment (not of strings that look like one)."""
    for path in paths:
        with open(path, 'rb') as fh:
            for tok in tokenize.tokenize(fh.readline):
                if tok.type == tokenize.COMMENT:
                    yield path, tok.start[0], tok.string


def selected_rules() -> set[str]:
    """The codes of every rule ruff.toml selects, from the installed ruff's own rule list."""
    config = tomllib.loads((Path(REPO) / 'ruff.toml').read_text())
    prefixes = tuple(config['lint']['select'])
    run = subprocess.run([PYTHON, '-m', 'ruff', 'rule', '--all', '--output-format', 'json'],
                         capture_output=True, text=True, timeout=120, check=True)
    codes = {rule['code'] for rule in json.loads(run.stdout) if rule['code']}
    return {code for code in codes if code.startswith(prefixes)}


def test_every_noqa_names_a_rule_the_linter_runs() -> None:
    rules = selected_rules()
    assert {'E402', 'F401', 'Q000', 'BLE001', 'RUF100'} <= rules
    unknown: list[str] = []
    bare: list[str] = []
    for path, number, comment in comments(sources()):
        for colon, codes in NOQA.findall(comment):
            where = f'{path.relative_to(REPO)}:{number}'
            if not colon:
                bare.append(where)
            unknown += [f'{where} {code}' for code in re.findall(r'[A-Z]+[0-9]+', codes)
                        if code not in rules]
    assert not bare, f'noqa without a rule code: {bare}'
    assert not unknown, f'noqa codes of rules ruff.toml does not select: {unknown}'


def test_make_test_runs_the_pinned_linter_and_type_checker() -> None:
    from test_dependencies import setup_literals
    pins = {re.split(r'[=<>]', req)[0]: req for req in setup_literals()['TEST']}
    assert re.fullmatch(r'ruff==[0-9.]+', pins['ruff']) and re.fullmatch(r'mypy==[0-9.]+',
                                                                          pins['mypy'])
    makefile = (Path(REPO) / 'Makefile').read_text()
    lint = makefile.split('\nlint:', 1)[1].split('\n\n', 1)[0]
    assert '-m ruff check' in lint and '-m mypy' in lint
    # make test runs `make lint` beside pytest, and its status counts.
    make = makefile.split('\ntest:', 1)[1].split('\n\n', 1)[0]
    assert re.search(r'\$\(MAKE\)[^\n]* lint >\$\(LINT_LOG\)', make), make
    assert '[ "$$lint" = 0 ] ||' in make and 'status=1' in make, make
    assert (Path(REPO) / '.ci' / 'run').read_text().rstrip().endswith('\nmake test')


# Paths that exist only on the machine a doc was written on: a checkout, a scratch folder,
# a home directory.
MACHINE_PATH = re.compile(r'/work/|/tmp/ccrl|/root\b|/home/[a-z]')


def test_docs_name_no_paths_of_a_development_machine() -> None:
    docs = [Path(REPO) / 'README.md', *sorted((Path(REPO) / 'docs').rglob('*.md')),
            *sorted((Path(REPO) / 'msg_docs').rglob('*.md'))]
    assert len(docs) > 5
    found = [f'{doc.relative_to(REPO)}:{n}: {line.strip()}' for doc in docs
             for n, line in enumerate(doc.read_text().splitlines(), 1)
             if MACHINE_PATH.search(line)]
    assert not found, '\n'.join(found)


MAX_DOCSTRING_LINES = 15
"""A function's or a class's docstring says what it is in a few lines; the reasons, rules and
choices live in its module's docstring or in docs/."""
MAX_MODULE_DOCSTRING_LINES = 100
"""A module's docstring is its contract (docs/modules.md is generated from them: test_modules_doc),
so it may be longer; at 100 lines a module says too much in one place (the longest: 75)."""


def test_docstrings_are_short_and_modules_hold_their_contract() -> None:
    import ast
    long = []
    for path in sorted((Path(REPO) / 'ccrl_ros').rglob('*.py')):
        tree = ast.parse(path.read_text())
        nodes = [tree, *(node for node in ast.walk(tree) if isinstance(
            node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)))]
        for node in nodes:
            doc = ast.get_docstring(node, clean=False)
            limit = MAX_MODULE_DOCSTRING_LINES if node is tree else MAX_DOCSTRING_LINES
            if doc and len(doc.splitlines()) > limit:
                name = getattr(node, 'name', '<module>')
                long.append(f'{path.relative_to(REPO)}: {name}: {len(doc.splitlines())} lines')
        # docs/modules.md is made from the docstrings: a docstring that sends its reader there
        # for the rest of its contract points at itself.
        if re.search(r'``docs/modules\.md``, "', path.read_text()):
            long.append(f'{path.relative_to(REPO)}: points to docs/modules.md for its contract')
    assert not long, '\n'.join(long)
