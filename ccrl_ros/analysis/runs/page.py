"""The parts of every HTML page of the analysis: the style, the one inline script, escaping,
numbers for people, tables and embedded plots (the run report, its advisor section and the
study report share them; none of them is below another)."""
from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

PAGE_BG = '#e8ecf1'
"""The page background; plots are white, cards are #f8f9fb (tests look for the plots)."""

CSS = f"""
* {{ box-sizing: border-box; }}
html {{ background: {PAGE_BG}; }}
body {{ margin: 0 auto; max-width: 1640px; padding: 18px 22px 40px;
  font: 14px/1.45 "DejaVu Sans", "Liberation Sans", Arial, sans-serif; color: #1d2430; }}
h1 {{ font-size: 24px; margin: 4px 0 2px; }}
h2 {{ font-size: 19px; margin: 0 0 6px; }}
h3 {{ font-size: 15px; margin: 14px 0 6px; }}
.sub {{ color: #5a6473; margin: 0 0 14px; }}
.card {{ background: #f8f9fb; border: 1px solid #cdd5df; border-radius: 8px;
  padding: 14px 16px; margin: 16px 0; }}
.verdict {{ padding: 7px 10px; border-radius: 6px; margin: 8px 0; font-weight: bold; }}
.ok {{ background: #d8f0dc; color: #14532d; border: 1px solid #9fd3aa; }}
.bad {{ background: #fbe0e0; color: #7f1d1d; border: 1px solid #eaa; }}
.warn {{ background: #fff4d1; color: #6b4e00; border: 1px solid #ecd48a; padding: 6px 10px;
  border-radius: 6px; margin: 6px 0; }}
.cols {{ display: flex; flex-wrap: wrap; gap: 18px; }}
.cols > div {{ flex: 1 1 360px; min-width: 300px; }}
table {{ border-collapse: collapse; font-size: 13px; }}
th, td {{ border: 1px solid #cdd5df; padding: 3px 8px; text-align: left; }}
th {{ background: #e3e8ef; }}
td.num {{ text-align: right; font-variant-numeric: tabular-nums; }}
tr.best td {{ background: #e4f4e7; font-weight: bold; }}
.plots {{ display: flex; flex-wrap: wrap; gap: 16px; margin-top: 8px; }}
figure {{ margin: 0; background: #ffffff; border: 1px solid #cdd5df; border-radius: 6px;
  padding: 6px; flex: 0 1 auto; }}
figure img {{ display: block; max-width: 100%; height: auto; }}
figcaption {{ font-size: 12px; color: #404a58; padding: 4px 2px 0; max-width: 780px; }}
details summary {{ cursor: pointer; margin: 8px 0; }}
.episodes {{ max-height: 480px; overflow: auto; display: inline-block; }}
code {{ font-size: 12px; background: #eef1f5; padding: 0 3px; border-radius: 3px; }}
"""

SCRIPT = """
<script>
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img.plot');
  var ok = 0;
  imgs.forEach(function (im) { if (im.complete && im.naturalWidth > 0) { ok += 1; } });
  document.documentElement.setAttribute('data-plots-decoded', ok + '/' + imgs.length);
});
</script>
"""


def esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def fmt(value: Any) -> str:
    """Numbers for people: integers plain, floats to 4 significant digits, NaN as '—'."""
    if value is None:
        return '—'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        if math.isnan(value):
            return '—'
        if math.isinf(value):
            return '∞' if value > 0 else '−∞'
        if value.is_integer() and abs(value) < 1e9:
            return str(int(value))
        return f'{value:.4g}'
    return str(value)


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]],
           classes: Sequence[str] | None = None, attrs: str = '') -> str:
    out = [f'<table{attrs}><thead><tr>']
    out += [f'<th>{esc(h)}</th>' for h in header]
    out.append('</tr></thead><tbody>')
    for i, row in enumerate(rows):
        cls = f' class="{classes[i]}"' if classes and classes[i] else ''
        cells = []
        for v in row:
            num = isinstance(v, (int, float)) and not isinstance(v, bool)
            cells.append(f'<td class="num">{esc(fmt(v))}</td>' if num
                         else f'<td>{esc(fmt(v))}</td>')
        out.append(f'<tr{cls}>' + ''.join(cells) + '</tr>')
    out.append('</tbody></table>')
    return ''.join(out)


def figure_html(path: str, titles: dict[str, str], captions: dict[str, str]) -> str:
    """One plot as a captioned ``<figure>``: its title and caption by file name."""
    name = Path(path).name
    title = esc(titles.get(name, name))
    return (f'<figure data-plot="{esc(name)}"><img class="plot" alt="{title}" '
            f'src="{_img(path)}"><figcaption><b>{title}.</b> '
            f'{esc(captions.get(name, ""))}</figcaption></figure>')


def _img(path: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode('ascii')
    return f'data:image/png;base64,{data}'
