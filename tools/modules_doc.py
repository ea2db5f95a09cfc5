"""Write docs/modules.md from the module docstrings of ccrl_ros: each module's contract lives
in its docstring, next to its code, and this file is their one generated view.

    python tools/modules_doc.py            # rewrite docs/modules.md (make modules-doc)
    python tools/modules_doc.py --check    # exit 1 if docs/modules.md is not what it makes

Reads the sources with ``ast`` (imports no ccrl_ros module). Sphinx roles (``:func:`x```)
become plain code; everything else is copied as written.
"""
from __future__ import annotations

import argparse
import ast
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
OUT = Path('docs') / 'modules.md'
HEADER = """# The modules in detail

Every module's contract, as its docstring states it. **Generated** from the module docstrings
by `make modules-doc` (`tools/modules_doc.py`): edit a module's docstring, not this file
(`test/test_modules_doc.py` fails when the two differ). The layers and where each idea lives:
[architecture.md](architecture.md).
"""
_ROLE = re.compile(r':(?:func|class|mod|meth|data|attr|exc|obj):`~?\.?([^`]+)`')


def module_name(path: Path, root: Path) -> str:
    """``ccrl_ros/core/world.py`` -> ``ccrl_ros.core.world`` (a package: its folder's name)."""
    parts = list(path.relative_to(root).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def sort_key(path: Path) -> tuple[str, ...]:
    """A package before its modules, the modules of a folder in name order."""
    parts = path.with_suffix('').parts
    return parts[:-1] + ('',) if parts[-1] == '__init__' else parts


def section(path: Path, root: Path) -> str:
    """The Markdown section of one module: its name, its file and its docstring."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding='utf-8'))) or '(No docstring.)'
    where = path.relative_to(root).as_posix()
    body = _ROLE.sub(r'`\1`', doc)
    return f'## {module_name(path, root)}\n\n(`{where}`)\n\n{body}\n'


def render(root: Path = REPO) -> str:
    """The text of docs/modules.md for the package under ``root``."""
    paths = sorted((root / 'ccrl_ros').rglob('*.py'), key=lambda p: sort_key(p.relative_to(root)))
    return '\n'.join([HEADER] + [section(p, root) for p in paths])


def main(argv: list[str] | None = None, root: Path = REPO) -> int:
    """Write (or, with ``--check``, compare) ``root``/docs/modules.md; the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='exit 1 if docs/modules.md is not what this script makes')
    args = parser.parse_args(argv)
    text, out = render(root), root / OUT
    if args.check:
        same = out.exists() and out.read_text(encoding='utf-8') == text
        if not same:
            print(f'{OUT} is stale: run make modules-doc', file=sys.stderr)
        return 0 if same else 1
    out.write_text(text, encoding='utf-8')
    print(f'wrote {OUT} ({len(text.splitlines())} lines)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
