"""The fit's resumable store: every measurement made, one JSON line each, in DIR/measured.jsonl.

A line is one run of some cells under one rule set at one size (``{"run": run_key, "size":
size key, "rules": labels, "cells": {cell key: statistics}, "steps": agent steps, "seconds":
wall time, "load": the 1-minute load average when it finished}``), or the advisor alone
(``"fig1"``). Lines are appended and flushed as soon as a
measurement finishes, so a killed fit loses at most the measurement it was making; reading
the file back gives every earlier one, and the search, being a pure function of the
measurements, replays to where it stopped. DIR/manifest.json names the code the measurements
came from (a digest of the modules that shape a session and the world files): a fit resumed
under other code is refused, since its old measurements would be mixed with new ones.
"""
from __future__ import annotations

import hashlib
import json
import os
from typing import Any, Iterable, Mapping

from ccrl_ros.errors import ConfigError
from ccrl_ros.fit.claims import CellStats
from ccrl_ros.resources import config_path

MEASURED = 'measured.jsonl'
MANIFEST = 'manifest.json'
FORMAT = 1

_CODE = ('config.py', 'paper.py', 'core/advisor.py', 'core/agent.py', 'core/learner.py',
         'core/rng.py', 'core/selftests.py', 'core/session.py', 'core/world.py',
         'engine/advisor_skill.py', 'engine/batch.py', 'engine/kernels.py', 'engine/sweep/plan.py',
         'engine/sweep/run.py', 'records/methods.py', 'core/measures.py',
         'fit/claims.py', 'fit/evaluate.py', 'fit/space.py')
"""The modules whose code decides a measurement (relative to the package)."""


def code_digest() -> str:
    """A digest of the code and worlds that decide a measurement (module docstring)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    h = hashlib.sha256()
    paths = [os.path.join(root, rel) for rel in _CODE]
    worlds = config_path('worlds')
    paths += sorted(os.path.join(worlds, f) for f in os.listdir(worlds) if f.endswith('.yaml'))
    for path in paths:
        with open(path, 'rb') as fh:
            h.update(os.path.basename(path).encode() + b'\0' + fh.read())
    return h.hexdigest()[:16]


class Store:
    """Measurements by (run key, size key): cell statistics, and Fig. 1 by (env key, tau)."""

    def __init__(self, out_dir: str | None) -> None:
        self.out_dir = out_dir
        self.cells: dict[tuple[str, str], dict[str, CellStats]] = {}
        self.fig1: dict[tuple[str, float], tuple[float, float]] = {}
        self.steps = 0
        self.seconds = 0.0
        self.lines = 0
        self.loads: list[float] = []
        """The 1-minute load average when each measurement finished (all runs)."""

    @property
    def path(self) -> str | None:
        return os.path.join(self.out_dir, MEASURED) if self.out_dir else None

    def open(self, resume: bool, force: bool, manifest: Mapping[str, Any]) -> int:
        """Start the store in ``out_dir``: read back earlier measurements when resuming.

        Returns how many measurements were read back. Without ``resume`` or ``force`` a
        directory that already holds measurements is refused (they are an hour's work);
        ``resume`` with ``force``, or where no fit was ever started, is refused too."""
        if self.out_dir is None:
            return 0
        man_path = os.path.join(self.out_dir, MANIFEST)
        path = self.path
        assert path is not None
        if resume and force:
            raise ConfigError('resume', '--resume continues the fit in --out, --force starts '
                              'it over: give one of them')
        if os.path.exists(self.out_dir) and not os.path.isdir(self.out_dir):
            raise ConfigError('out', f'{self.out_dir} exists and is not a directory')
        if resume and not (os.path.isfile(man_path) or os.path.isfile(path)):
            raise ConfigError('resume', f'{self.out_dir} holds no fit to resume (no {MANIFEST} '
                              f'or {MEASURED}); run without --resume to start one')
        os.makedirs(self.out_dir, exist_ok=True)
        exists = os.path.exists(path) and os.path.getsize(path) > 0
        if exists and not (resume or force):
            raise ConfigError('out', f'{self.out_dir} holds the measurements of an earlier fit; '
                              'give --resume to continue it or --force to start again')
        if exists and resume and not force:
            try:
                with open(man_path, encoding='utf-8') as fh:
                    old = json.load(fh)
            except (OSError, ValueError):
                old = {}
            if old.get('code') != manifest.get('code') or old.get('format') != FORMAT:
                raise ConfigError('resume', f'{self.out_dir} was measured by other code '
                                  f'(digest {old.get("code")}, now {manifest.get("code")}); '
                                  'give --force to start again')
            self._read(path)
        elif exists:
            os.remove(path)
        with open(man_path + '.tmp', 'w', encoding='utf-8') as fh:
            json.dump({**manifest, 'format': FORMAT}, fh, indent=1, sort_keys=True)
        os.replace(man_path + '.tmp', man_path)
        return self.lines

    def _read(self, path: str) -> None:
        with open(path, encoding='utf-8') as fh:
            for number, line in enumerate(fh, 1):
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                except ValueError:
                    # A line cut by a kill is the last one: everything before it is whole.
                    if fh.read().strip():
                        raise ConfigError('resume', f'{path}: line {number} is not JSON')
                    break
                self._add(rec)

    def _add(self, rec: Mapping[str, Any]) -> None:
        self.lines += 1
        self.steps += int(rec.get('steps', 0))
        self.seconds += float(rec.get('seconds', 0.0))
        if 'load' in rec:
            self.loads.append(float(rec['load']))
        if 'fig1' in rec:
            for tau, value in rec['fig1'].items():
                self.fig1[(rec['env'], float(tau))] = (float(value[0]), float(value[1]))
            return
        slot = self.cells.setdefault((rec['run'], rec['size']), {})
        for key, stats in rec['cells'].items():
            slot[key] = CellStats.from_json(stats)

    def _append(self, rec: dict[str, Any]) -> None:
        rec['load'] = round(os.getloadavg()[0], 2)
        self._add(rec)
        if self.path is None:
            return
        with open(self.path, 'a', encoding='utf-8') as fh:
            fh.write(json.dumps(rec, sort_keys=True) + '\n')
            fh.flush()

    def missing(self, run: str, size: str, keys: Iterable[str]) -> list[str]:
        have = self.cells.get((run, size), {})
        return [k for k in keys if k not in have]

    def get(self, run: str, size: str) -> dict[str, CellStats]:
        return self.cells.get((run, size), {})

    def add_cells(self, run: str, size: str, labels: list[str],
                  cells: Mapping[str, CellStats], steps: int, seconds: float) -> None:
        self._append({'run': run, 'size': size, 'rules': labels, 'steps': steps,
                      'seconds': round(seconds, 3),
                      'cells': {k: v.to_json() for k, v in cells.items()}})

    def add_fig1(self, env: str, values: Mapping[float, tuple[float, float]],
                 seconds: float) -> None:
        self._append({'env': env, 'seconds': round(seconds, 3),
                      'fig1': {repr(float(t)): list(v) for t, v in values.items()}})
