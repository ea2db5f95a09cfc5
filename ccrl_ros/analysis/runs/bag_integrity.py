"""Do the recorded configuration, world, episodes and final status of a run agree?

A bag records the session's configuration once (``session_config``), but other recorded facts
depend on it: the world the simulator published, the episodes in the bag, the supervisor's
final status, and the start and end lines every node logs on ``/rosout``
(``protocol.START_LINES``). A ``session_config`` changed after the fact disagrees with some of
them. ``check_run(run)`` returns one line per disagreement; ``checked(run)`` says which sources
there were to compare with; the audit reports each finding as a ``consistency`` departure, the
analysis as a warning. docs/analysis.md says what can and cannot be checked.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ccrl_ros.analysis.runs.bag_episodes import RecordedRun
from ccrl_ros.config import SessionConfig
from ccrl_ros.records import methods
from ccrl_ros.core.world import load_world
from ccrl_ros.errors import CcrlError
from ccrl_ros.protocol import START_LINES


@dataclass(frozen=True)
class Claim:
    """One recorded statement about the session: ``value`` of ``key`` according to
    ``source``."""

    source: str
    key: str
    value: str


DONE = "learner's session-done line"


def _g(x: float) -> str:
    return f'{x:g}'


def _logs(run: RecordedRun) -> list[tuple[str, str]]:
    """``(node, text)`` of the run's own nodes from its /rosout lines."""
    prefix = run.namespace.strip('/').replace('/', '.')
    out = []
    for name, text in getattr(run, 'logs', []):
        head, _, node = name.rpartition('.')
        if head == prefix:
            out.append((node, text))
    return out


def log_claims(run: RecordedRun) -> list[Claim]:
    """What the nodes' start and end lines on /rosout say about the session."""
    out: list[Claim] = []
    for node, text in _logs(run):
        for kind, (pattern, keys) in START_LINES.items():
            m = pattern.search(text)
            if m is None:
                continue
            values = dict(zip(keys, m.groups()))
            if kind == 'advisor':
                i = values.pop('index')
                out += [Claim(f'advisor {i} log', f'advisor {i} {k}', v)
                        for k, v in values.items()]
            else:
                who = DONE if kind == 'learner_done' else f'{kind} log'
                out += [Claim(who, k, v) for k, v in values.items()]
    return out


def end_claims(run: RecordedRun) -> list[Claim]:
    """How many episodes the session ran, according to what recorded its end.

    Sources: the supervisor's final status (``episodes_done``), the learner's ``session
    done`` log line. (A learner session-end message on the wire goes here as a third.)"""
    out = []
    status = run.final_status
    if status is not None and status.get('episodes_done', '').strip().isdigit():
        out.append(Claim("the supervisor's final status", 'episodes',
                         status['episodes_done'].strip()))
    out += [c for c in log_claims(run) if c.source == DONE]
    return out


def _world_name(cfg: SessionConfig) -> str:
    """The name the nodes log for the config's world (a world file: the name inside)."""
    name = str(cfg.world)
    if '/' in name or name.endswith(('.yaml', '.yml')):
        try:
            return load_world(name).name
        except CcrlError:
            return name
    return name


def config_claims(cfg: SessionConfig, episodes: int | None = None) -> dict[str, str]:
    """The session_config's values, in the form the other sources state them (``episodes``:
    its episode count, where the run was read for another)."""
    world = _world_name(cfg)
    out = {'method': cfg.method.method, 'lam': _g(cfg.method.lam),
           'omega': _g(cfg.method.omega), 'k': str(cfg.method.k),
           'episodes': str(cfg.episodes if episodes is None else episodes),
           'seed': str(cfg.seed), 'world': world,
           'collision': str(cfg.env.collision), 'max_steps': str(cfg.env.max_steps)}
    for i, a in enumerate(cfg.advisor_list):
        out.update({f'advisor {i} model': a.model, f'advisor {i} tau': _g(a.tau),
                    f'advisor {i} view': a.view, f'advisor {i} seed': str(cfg.seed),
                    f'advisor {i} world': world})
    return out


def _same(key: str, mine: str, theirs: str) -> bool:
    if mine == theirs:
        return True
    try:
        a, b = float(mine), float(theirs)
    except ValueError:
        return False
    return a == b or (math.isinf(a) and math.isinf(b) and a == b)


def _world_findings(run: RecordedRun) -> list[str]:
    cfg, world = run.config, run.world
    name = str(cfg.world)
    if name == world.name or _world_name(cfg) == world.name:
        return []
    try:
        named = load_world(name)
    except CcrlError:
        return [f'session_config names world {name!r}, but the simulator published world '
                f'{world.name!r} (and {name!r} is not a world this installation knows)']
    mine, theirs = named.to_mapping(), world.to_mapping()
    keys = [k for k in mine if k not in ('name', 'generator', 'source')
            and mine.get(k) != theirs.get(k)]
    if keys or named.name != world.name:
        return [f'session_config names world {name!r}, but the simulator published world '
                f'{world.name!r}' + (f' (differing in {", ".join(keys)})' if keys else '')]
    return []


def recorded_episodes(run: RecordedRun) -> int | None:
    """How many episodes the recording itself says the session had, where session_config
    says otherwise (None if they agree): what the session's end states (the supervisor's final
    status, the learner's session-done line) if that is one number, else the last episode
    the bag holds decisions or summaries of, if beyond session_config's count."""
    configured = _configured_episodes(run)
    ends = {int(c.value) for c in end_claims(run)}
    present = max([0] + list(run.decisions) + list(run.summaries))
    if len(ends) == 1:
        (n,) = ends
        if n >= 1 and n >= present:
            return None if n == configured else n
    return present if present > configured else None


def _configured_episodes(run: RecordedRun) -> int:
    """session_config's episode count (the run may be read for another: ``load_run``)."""
    return run.config_episodes if run.config_episodes is not None else run.config.episodes


def check_run(run: RecordedRun) -> list[str]:
    """Every disagreement between the run's session_config and the other recorded facts
    (see the module docstring); empty if they all agree."""
    cfg = run.config
    configured = _configured_episodes(run)
    out = _world_findings(run)
    # Episodes present beyond the configured count: the analysis would drop them silently.
    present = max([0] + list(run.decisions) + list(run.summaries))
    if present > configured:
        out.append(f'the bag holds episodes up to {present} (decisions and summaries), but '
                   f'session_config says the session has {configured} episodes')
    for claim in end_claims(run):
        n = int(claim.value)
        if n != configured:
            out.append(f'{claim.source} says the session ran {n} episodes, session_config '
                       f'says {configured}')
        summaries = max([0] + list(run.summaries))
        if n > summaries and claim.source.startswith('the supervisor'):
            out.append(f'{claim.source} counts {n} episodes, but the bag holds episode '
                       f'summaries only up to {summaries}')
    mine = config_claims(cfg, configured)
    seen: set[tuple[str, str, str]] = set()
    for claim in log_claims(run):
        if claim.key not in mine or (claim.source, claim.key, claim.value) in seen:
            continue
        seen.add((claim.source, claim.key, claim.value))
        if claim.source == DONE:
            continue   # reported with the end claims above
        if not _same(claim.key, mine[claim.key], claim.value):
            out.append(f'the {claim.source} gives {claim.key} {claim.value}, session_config '
                       f'{mine[claim.key]}')
    if methods.method(cfg.method.method).budgeted:
        helped = sum(sum(h) for h in run.helped_by())
        if helped > cfg.method.budget:
            out.append(f'the episodes were helped on {helped} steps, more than the advice '
                       f'budget of {cfg.method.budget} in session_config')
    return out


def checked(run: RecordedRun) -> list[str]:
    """What the session_config was compared with (for a note)."""
    sources = ['the recorded world', 'the episodes present']
    if end_claims(run):
        sources.append("the session's end (" + ', '.join(sorted({
            c.source for c in end_claims(run)})) + ')')
    logs = sorted({c.source for c in log_claims(run)} - {DONE})
    if logs:
        sources.append("the nodes' start lines (" + ', '.join(logs) + ')')
    return sources


def describe(run: RecordedRun) -> dict[str, Any]:
    """The claims, for a report or a test: ``{'config': ..., 'logs': ..., 'end': ...}``."""
    return {'config': config_claims(run.config, _configured_episodes(run)),
            'logs': [c.__dict__ for c in log_claims(run)],
            'end': [c.__dict__ for c in end_claims(run)]}
