"""The advisor station's latency for a person, in the real headless browser.

A station node (its own process, world I), a request_advice client in this process playing
the learner, and Debian's headless Chromium on the station's page playing the person:

* request -> shown: from the moment the client sends a request to the moment the page's
  element ``data-request-id`` shows it (the page's MutationObserver notes ``Date.now()`` in
  ``window.stationShown``; the same machine's clock);
* click -> reply sent: from the click on the move's button (``window.stationSent``, noted by
  the page's click handler) to the station's reply (its ``request_advice/_service_event``
  event 2, response sent, ``info.stamp``).

    python benchmarks/station.py                  # 120 requests
    python benchmarks/station.py --requests 300 --json out.json

Prints the median and the 95th percentile of each (milliseconds); the target is at most
100 ms at the 95th percentile on loopback. Domain: --domain (default 223).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, 'test'))


def percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    k = (len(s) - 1) * q
    lo = int(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--requests', type=int, default=120)
    ap.add_argument('--domain', type=int, default=223)
    ap.add_argument('--json', default='')
    args = ap.parse_args()
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                      ROS_DOMAIN_ID=str(args.domain))
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ccrl_ros.core.world import load_world
    from station_browser import Asker, Browser, start_line, why_no_browser
    why = why_no_browser()
    if why:
        print(f'station benchmark: cannot run: {why}', file=sys.stderr)
        return 2
    log = tempfile.NamedTemporaryFile('w', suffix='.log', delete=False).name
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, '-m', 'ccrl_ros.nodes.station', '--ros-args',
                             '-r', '__ns:=/bench', '-p', 'timeout:=30.0'],
                            stdout=open(log, 'w'), stderr=subprocess.STDOUT, cwd=REPO)
    browser = asker = None
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=args.domain,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        _name, url = start_line(log, 60.0, proc)
        started = time.monotonic() - t0
        browser = Browser()
        browser.open(url)
        asker = Asker(context, '/bench')
        world = load_world('I')
        free = [c for c in ((x, y, z) for x in range(10) for y in range(10) for z in range(10))
                if c not in world.obstacles and c != world.goal]
        shown_ms, reply_ms, arrived_ms = [], [], []
        for i in range(args.requests):
            cell = free[(i * 37) % len(free)]
            future, rid, sent = asker.ask(cell, episode=1 + i // 50, step=i % 50)
            browser.wait(lambda: browser.request_id() == str(rid), 30.0, f'request {rid}')
            browser.click_move(i % 6)
            ok, reason = asker.reply(future)
            assert ok and reason == f'request_id={rid} action={i % 6}', reason
            marks = browser.driver.execute_script(
                'return [window.stationShown[arguments[0]], window.stationSent[arguments[0]],'
                ' Number(document.querySelector("[data-request-id]").dataset.arrived)];',
                str(rid))
            arrived_ms.append(marks[2] * 1000.0 - sent * 1000.0)
            replied = asker.response_stamp(rid)
            shown_ms.append(marks[0] - sent * 1000.0)
            if (i + 1) % 20 == 0:
                print(f'{i + 1} requests: request -> shown median '
                      f'{statistics.median(shown_ms):.1f} ms so far', flush=True)
            reply_ms.append(replied * 1000.0 - marks[1])
        result = {'requests': args.requests, 'station_start_s': round(started, 2),
                  'request_to_shown_ms': {'median': statistics.median(shown_ms),
                                          'p95': percentile(shown_ms, 0.95),
                                          'max': max(shown_ms)},
                  'sent_to_station_ms': {'median': statistics.median(arrived_ms),
                                         'p95': percentile(arrived_ms, 0.95),
                                         'max': max(arrived_ms)},
                  'click_to_reply_ms': {'median': statistics.median(reply_ms),
                                        'p95': percentile(reply_ms, 0.95),
                                        'max': max(reply_ms)},
                  'load_average': os.getloadavg()[0]}
        for key in ('request_to_shown_ms', 'sent_to_station_ms', 'click_to_reply_ms'):
            r = result[key]
            print(f'{key}: median {r["median"]:.1f}, p95 {r["p95"]:.1f}, max {r["max"]:.1f} '
                  f'over {args.requests}')
        print(f'station start to its start line: {started:.2f} s; load average '
              f'{result["load_average"]:.1f}')
        if args.json:
            with open(args.json, 'w', encoding='utf-8') as f:
                json.dump(result, f, indent=1)
        return 0
    except Exception:
        if browser is not None:  # why the page failed, if it says (e.g. NiceGUI reloaded it)
            for line in browser.console():
                if 'ReadPixels' not in line:
                    print(f'page console: {line}', file=sys.stderr)
        raise
    finally:
        if asker is not None:
            asker.close()
        if browser is not None:
            browser.close()
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
        rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    sys.exit(main())
