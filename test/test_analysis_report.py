"""report.html renders in a real headless Chromium with every plot present.

The page is rendered to a PNG (``ccrl_ros.analysis.runs.browser``) and the pixels are analysed:
each plot is a pure-white region (matplotlib's figure background inside its white frame) on the
non-white page, so the outermost white regions of the screenshot are the plots. There must be
one per embedded PNG, in the order of the page, as wide as the PNG, with drawn content (ink
and coloured lines) inside. The DOM after load must show every image decoded.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from ccrl_ros.analysis.runs import browser
from ccrl_ros.analysis.runs.advisor_session import PLOT_FILES as ADVISOR_PLOTS
from ccrl_ros.analysis.runs.bag_plots import PLOT_FILES
from ccrl_ros.analysis.runs.bag_report import analyze
from ccrl_ros.analysis.runs.page import PAGE_BG
from test_analysis_bags import CASES, write_session_bag

CHROMIUM = browser.find_chromium()
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason=browser.why_not_found())


@pytest.fixture(scope='module')
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp('report')
    bags = []
    for name in ('ccrl_random_rejects', 'ia_expert'):
        write_session_bag(CASES[name], root / name)
        bags.append(str(root / name))
    analyze(bags, str(root / 'out'))
    return root / 'out' / 'report.html'


def test_the_report_is_self_contained(report):
    text = report.read_text()
    assert text.count('<img class="plot"') == 2 * (len(PLOT_FILES) + len(ADVISOR_PLOTS))
    assert 'src="data:image/png;base64,' in text
    # No reference to anything outside the page.
    assert not re.search(r'(src|href)="(?!data:)', text)
    assert 'http://' not in text and 'https://' not in text
    assert 'id="comparison-table"' in text and 'Score' in text


def _white_regions(img: np.ndarray, min_w: int, min_h: int) -> list[tuple[int, int, int, int]]:
    """Bounding boxes (top, left, bottom, right) of the outermost large pure-white regions."""
    from scipy import ndimage
    white = np.all(img[:, :, :3] == 255, axis=2)
    labels, n = ndimage.label(white)
    boxes = []
    for sl in ndimage.find_objects(labels):
        if sl is None:
            continue
        top, bottom = sl[0].start, sl[0].stop
        left, right = sl[1].start, sl[1].stop
        if right - left >= min_w and bottom - top >= min_h:
            boxes.append((top, left, bottom, right))
    outer = [b for b in boxes if not any(o != b and o[0] <= b[0] and o[1] <= b[1]
                                         and o[2] >= b[2] and o[3] >= b[3] for o in boxes)]
    return sorted(outer)


@needs_chromium
def test_chromium_renders_every_plot(report, tmp_path):
    from PIL import Image
    dom = browser.dump_dom(report)
    n_plots = 2 * (len(PLOT_FILES) + len(ADVISOR_PLOTS))
    assert f'data-plots-decoded="{n_plots}/{n_plots}"' in dom

    shot = browser.screenshot(report, tmp_path / 'shot.png', width=1400, height=15000)
    img = np.asarray(Image.open(shot).convert('RGB'))
    assert img.shape[:2] == (15000, 1400)
    bg = tuple(int(PAGE_BG[i:i + 2], 16) for i in (1, 3, 5))
    # The whole page fitted: its last rows are the page background.
    assert (np.abs(img[-20:].astype(int) - bg).max(axis=2) <= 2).mean() > 0.99

    regions = _white_regions(img, 300, 200)
    assert len(regions) == n_plots, regions
    pngs = [p for d in ('ccrl_random_rejects', 'ia_expert') for p in
            (report.parent / d / name for name in PLOT_FILES + ADVISOR_PLOTS)]
    for (top, left, bottom, right), png in zip(regions, pngs):
        width = Image.open(png).size[0]
        assert abs((right - left) - (width + 12)) <= 4, (png.name, right - left, width)
        area = img[top:bottom, left:right].astype(int)
        ink = (area.max(axis=2) < 200).mean()                 # text, axes, lines
        colour = ((area.max(axis=2) - area.min(axis=2)) > 80).mean()   # coloured data
        assert ink > 0.005, (png.name, ink)
        assert colour > 0.002, (png.name, colour)
