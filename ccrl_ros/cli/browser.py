"""``python -m ccrl_ros.cli.browser [PAGE [PNG]]``: find Chromium, optionally screenshot a page;
the work is analysis/runs/browser.py's."""
from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    """Print the browser found (or why not); with PAGE, screenshot it into PNG."""
    from ccrl_ros.analysis.runs.browser import (BrowserError, find_chromium, screenshot,
                                                why_not_found)
    p = argparse.ArgumentParser(prog='python -m ccrl_ros.cli.browser',
                                description='find Chromium; optionally screenshot a page')
    p.add_argument('page', nargs='?')
    p.add_argument('png', nargs='?')
    p.add_argument('--size', default='1400x4000', help='WIDTHxHEIGHT of the window')
    args = p.parse_args(argv)
    exe = find_chromium()
    if args.page is None:
        print(exe or why_not_found())
        return 0 if exe else 1
    try:
        w, h = (int(v) for v in args.size.lower().split('x'))
        print(screenshot(args.page, args.png or 'screenshot.png', w, h))
    except (BrowserError, ValueError) as err:
        print(f'browser: {err}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
