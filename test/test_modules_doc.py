"""docs/modules.md is generated from the module docstrings (tools/modules_doc.py, ``make
modules-doc``): the file in docs/ is what the script makes now, and what it makes follows the
docstrings. Pure: reads sources, imports no ccrl_ros module through the script."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

from conftest import REPO

SCRIPT = Path(REPO) / 'tools' / 'modules_doc.py'


def _tool():
    spec = importlib.util.spec_from_file_location('modules_doc', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_docs_modules_md_is_what_the_script_makes_from_the_docstrings() -> None:
    made = _tool().render()
    assert (Path(REPO) / 'docs' / 'modules.md').read_text(encoding='utf-8') == made, \
        'docs/modules.md is stale: run make modules-doc'


def test_every_module_has_its_section_with_its_docstring(tmp_path) -> None:
    pkg = tmp_path / 'ccrl_ros' / 'core'
    pkg.mkdir(parents=True)
    (tmp_path / 'ccrl_ros' / '__init__.py').write_text('"""The package."""\n')
    (pkg / '__init__.py').write_text('')
    (pkg / 'world.py').write_text('"""A world.\n\nIts file: :func:`load_world` reads it.\n"""\n'
                                  'X = 1\n')
    text = _tool().render(tmp_path)
    assert text.index('## ccrl_ros\n') < text.index('## ccrl_ros.core\n') \
        < text.index('## ccrl_ros.core.world\n')
    assert '(`ccrl_ros/core/world.py`)\n\nA world.\n\nIts file: `load_world` reads it.\n' in text
    assert '## ccrl_ros.core\n\n(`ccrl_ros/core/__init__.py`)\n\n(No docstring.)\n' in text


def test_check_mode_fails_on_a_stale_file_and_passes_once_regenerated(tmp_path) -> None:
    tool = _tool()
    (tmp_path / 'ccrl_ros').mkdir()
    (tmp_path / 'ccrl_ros' / 'paper.py').write_text('"""The paper\'s numbers."""\n')
    (tmp_path / 'docs').mkdir()
    (tmp_path / 'docs' / 'modules.md').write_text('# an old hand-written file\n')
    assert tool.main(['--check'], tmp_path) == 1
    assert tool.main([], tmp_path) == 0
    assert tool.main(['--check'], tmp_path) == 0
    assert "The paper's numbers." in (tmp_path / 'docs' / 'modules.md').read_text()
    fresh = subprocess.run([sys.executable, str(SCRIPT), '--check'], capture_output=True,
                           text=True, cwd=REPO, timeout=120)
    assert fresh.returncode == 0, fresh.stderr
