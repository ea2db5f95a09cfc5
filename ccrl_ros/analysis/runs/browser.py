"""Find a headless Chromium and let it render a page: screenshots and the DOM after load.

    python -m ccrl_ros.cli.browser                       # prints the browser found, or why not
    python -m ccrl_ros.cli.browser out/report.html shot.png --size 1400x5000

Used by the tests of ``report.html``, and handy by hand (above).

Where the browser comes from: ``$CCRL_CHROMIUM`` if set, else the first of ``chromium``,
``chromium-browser``, ``google-chrome``, ``google-chrome-stable`` on ``PATH``, else the usual
install paths (Debian's package ``chromium`` puts it in ``/usr/bin/chromium``). Nothing here
depends on the Makefile or on a virtual environment.

Every run uses a fresh, temporary profile and the flags that keep a headless browser quiet
and local: no sandbox (it runs as root in CI), no GPU, no QUIC, no first-run UI, no background
networking, component updates or sync.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from ccrl_ros.errors import CcrlError

NAMES = ('chromium', 'chromium-browser', 'google-chrome', 'google-chrome-stable')
PATHS = ('/usr/bin/chromium', '/usr/lib/chromium/chromium', '/usr/bin/chromium-browser',
         '/snap/bin/chromium', '/usr/bin/google-chrome',
         '/opt/google/chrome/google-chrome')
FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
         '--disable-background-networking', '--disable-component-update', '--disable-sync',
         '--hide-scrollbars', '--force-device-scale-factor=1', '--disable-dev-shm-usage')


class BrowserError(CcrlError):
    """No browser, or it failed to render the page."""


def find_chromium() -> str | None:
    """The path of a Chromium (or Chrome) executable, or None."""
    env = os.environ.get('CCRL_CHROMIUM')
    if env:
        return env if os.access(env, os.X_OK) else None
    for name in NAMES:
        found = shutil.which(name)
        if found:
            return found
    for path in PATHS:
        if os.access(path, os.X_OK):
            return path
    return None


def why_not_found() -> str:
    return ('no Chromium found (looked at $CCRL_CHROMIUM, ' + ', '.join(NAMES) + ' on PATH and '
            + ', '.join(PATHS) + '); on Debian: apt-get install chromium')


def _url(page: Path | str) -> str:
    page = str(page)
    return page if '://' in page else Path(page).resolve().as_uri()


def _run(extra: list[str], page: Path | str, timeout: float) -> subprocess.CompletedProcess:
    exe = find_chromium()
    if exe is None:
        raise BrowserError(why_not_found())
    with tempfile.TemporaryDirectory(prefix='ccrl-chromium-') as profile:
        cmd = [exe, *FLAGS, f'--user-data-dir={profile}', *extra, _url(page)]
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                                  stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            raise BrowserError(f'{exe} did not finish within {timeout:g} s') from None


def screenshot(page: Path | str, png: Path | str, width: int = 1400, height: int = 4000,
               timeout: float = 120.0) -> Path:
    """Render ``page`` (a file or URL) in a ``width`` x ``height`` window into ``png``."""
    png = Path(png).resolve()
    if png.exists():
        png.unlink()
    proc = _run([f'--screenshot={png}', f'--window-size={width},{height}',
                 '--virtual-time-budget=5000'], page, timeout)
    if not png.is_file():
        tail = ' '.join((proc.stderr or proc.stdout).split())[-300:]
        raise BrowserError(f'no screenshot written (exit {proc.returncode}): {tail}')
    return png


def dump_dom(page: Path | str, timeout: float = 120.0) -> str:
    """The page's DOM after load (scripts run), as HTML text."""
    proc = _run(['--dump-dom', '--virtual-time-budget=5000'], page, timeout)
    if proc.returncode != 0 or not proc.stdout.strip():
        tail = ' '.join(proc.stderr.split())[-300:]
        raise BrowserError(f'--dump-dom failed (exit {proc.returncode}): {tail}')
    return proc.stdout


if __name__ == '__main__':   # the command line moved to ccrl_ros/cli/ (issue 25)
    raise SystemExit('python -m ccrl_ros.analysis.runs.browser is now '
                     'python -m ccrl_ros.cli.browser')
