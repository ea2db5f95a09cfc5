"""``ccrl audit BAG``: does the recorded run follow the algorithm? (rosbags only, no rclpy)

The audit re-executes the session from what the bag recorded and compares, in the order the
run happened, every recorded fact with what the algorithm gives: the configuration, every
supervisor decision (a fresh core ``Supervisor`` fed the recorded results), the protocol of
every episode, every move of the learner (whether it asked, whom, and the advice or its own
Boltzmann choice), every simulator transition, every episode summary and the final status.
The first departure is reported with its place and exits 1 (``--all``: up to ``--max``); a
bag missing messages is audited where checkable (exit 3). docs/analysis.md ("The audit") has
the checks in full and what a gap in the bag costs; :data:`EXIT_CODES` the exit statuses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ccrl_ros.analysis.runs.audit_result import (CHECKS, EXIT_CODES, EXIT_CONFORMS,  # noqa: F401
                                                 EXIT_DEPARTS, EXIT_PARTIAL, EXIT_UNREADABLE,
                                                 AuditResult, Departure)
from ccrl_ros.analysis.runs.bag_episodes import Episode, RecordedRun, load_run
from ccrl_ros import protocol
from ccrl_ros.analysis.runs.bag_integrity import check_run, checked
from ccrl_ros.protocol import RESET, Action, Observation, get_float, get_int, recorded_order
from ccrl_ros.core import rng
from ccrl_ros.records import methods
from ccrl_ros.core.agent import Learner
from ccrl_ros.core.learner import inverse_temperature, q_update, row_width, softmax_choice
from ccrl_ros.core.selftests import (MODE_CONVERGED, MODE_GUIDED, MODE_NAMES, MODE_REJECTED,
                                     MODE_WARMUP, Decision, Supervisor)
from ccrl_ros.core.world import EVENT_GOAL, GridWorld, load_world


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _i(values: dict[str, str], key: str) -> int | None:
    """A recorded int, None if missing or unreadable."""
    return get_int(values, key, None)


def _num(x: float) -> str:
    return 'undefined' if math.isnan(x) else repr(x)


def explain(decision: Decision, sup: Supervisor) -> str:
    """Why the rules give ``decision`` (for the departure message)."""
    cfg = sup.cfg
    if not sup.asks:
        return f'method {cfg.method} never asks per episode'
    if decision.mode == MODE_REJECTED:
        return f'advice refused since episode {sup.rejected_at} (ML {decision.ml} > ' \
               f'Omega {cfg.omega:g}, eq. 4)'
    if decision.mode == MODE_CONVERGED:
        return f'convergence rule ({cfg.convergence}): the last {2 * cfg.k} results are ' \
               f'equal{" and reached the goal" if cfg.convergence == "goal" else ""}'
    if decision.mode == MODE_WARMUP or math.isnan(decision.ir):
        return f'fewer than 2K = {2 * cfg.k} results, IR undefined (warmup: {cfg.warmup})'
    rel = '<' if decision.ir < cfg.lam else '>='
    return f'IR = {decision.ir!r} {rel} Lambda {cfg.lam:g} (eq. 2; T_c {decision.t_c!r}, ' \
           f'T_p {decision.t_p!r})'


_STOP, _SKIP = 'stop', 'skip'
"""check_action's verdicts: the audit stops; the episode's remaining moves are not checked."""


@dataclass
class _Step:
    """The move being checked: step ``t`` of episode ``n``, move ``a`` from ``state``."""

    n: int
    t: int
    state: int
    a: int
    guided: bool
    order: tuple[int, ...]
    """The decision's ranking of the advisors."""
    inv_temp: float
    """1 / T of the episode (eq. 7)."""


class _Audit:
    def __init__(self, run: RecordedRun, world: GridWorld, limit: int) -> None:
        self.run = run
        self.cfg = run.config
        self.world = world
        self.trans = world.compile(run.env)
        self.limit = limit
        self.result = AuditResult(path=run.path, episodes=len(run.episodes),
                                  of_episodes=run.config.episodes,
                                  warnings=list(run.warnings), missing=run.missing_text())
        self.counts = self.result.counts
        for key in ('decisions', 'transitions', 'own_moves', 'advised_moves', 'asks',
                    'summaries'):
            self.counts[key] = 0
        self.q = np.zeros((world.n_states, 6), dtype=np.float64)
        self.key = rng.stream_key(self.cfg.seed, rng.STREAM_LEARNER)
        self.unchecked_moves = 0
        # The core's request rules over the replayed Q table (and its advice budget).
        self.learner = Learner(self.cfg, world.n_states, q=self.q)
        self.q_lost = ''
        """Why the learner's Q table (and budget) is unknown from here on ('' while known)."""
        self.sup_lost = ''
        """Why the supervisor's state is unknown from here on ('' while known)."""
        self.rebuilt: dict[int, int] = {}
        """Episode -> unrecorded actions rebuilt from its observations."""

    def depart(self, check: str, message: str, episode: int = 0,
               step: int | None = None) -> bool:
        """Record a departure; True when the audit should stop. Past the first, one per
        episode and kind of check (a departure tends to repeat on every later step)."""
        if any(d.check == check and d.episode == episode for d in self.result.departures):
            return False
        self.result.departures.append(Departure(check, message, episode, step))
        return len(self.result.departures) >= self.limit

    # -- the run ---------------------------------------------------------------------------

    def run_all(self) -> AuditResult:
        # The recorded config against the recorded world, episodes, end and start lines.
        findings = check_run(self.run)
        if findings and self.depart('consistency', '; '.join(findings)):
            return self.result
        if self.check_configuration():
            return self.result
        sup = Supervisor(self.cfg.method, self.run.env.max_steps,
                         n_advisors=len(self.cfg.advisor_list))
        complete = {ep.episode: ep for ep in self.run.episodes}
        for n in range(1, self.cfg.episodes + 1):
            if n in complete:
                unchecked = [text for text, lost in (
                    (f"the supervisor's decisions not checked, its state unknown after "
                     f'{self.sup_lost}', self.sup_lost),
                    (f"the learner's moves not checked, its Q table unknown after "
                     f'{self.q_lost}', self.q_lost)) if lost]
                if self.check_episode(complete[n], sup):
                    return self.result
                if unchecked:
                    self.result.partly[n] = unchecked
                else:
                    self.result.full.append(n)
            elif n in self.run.incomplete:
                if self.check_incomplete(self.run.incomplete[n], sup):
                    return self.result
            else:
                self.lose_supervisor(f'episode {n}')
                self.lose_learner(f'episode {n}')
        self.check_final(sup)
        self.add_notes()
        if not self.q_lost and not self.result.departures:
            self.result.q = self.q
        return self.result

    def lose_supervisor(self, why: str) -> None:
        if not self.sup_lost:
            self.sup_lost = why

    def lose_learner(self, why: str) -> None:
        if not self.q_lost:
            self.q_lost = why

    def check_incomplete(self, ep: Episode, sup: Supervisor) -> bool:
        """An episode the bag holds in part: its decision (if the supervisor's state is
        known), its recorded moves against the world, the learner's Q table through it (the
        unrecorded actions rebuilt where possible); True when the audit should stop."""
        n = ep.episode
        rec = ep.decision
        if rec is not None and not self.sup_lost:
            if self.check_decision(n, rec, sup):
                return True
        elif not self.sup_lost:
            sup.decide()  # what was decided is not recorded, but the state moves on alike
        if self.check_partial_moves(ep, _i(rec or {}, 'mode') == MODE_GUIDED,
                                    recorded_order(rec or {})):
            return True
        s = ep.summary
        if s is None:
            self.lose_supervisor(f'episode {n}')
            self.lose_learner(f'episode {n}')
        elif not self.sup_lost:
            counts = ep.helped_counts(len(self.cfg.advisor_list))
            sup.record(_i(s, 'steps') or 0, s.get('reached', '').lower() == 'true',
                       sum(counts), counts)
        return False

    def check_partial_moves(self, ep: Episode, guided: bool, order: tuple[int, ...] | None
                            ) -> bool:
        n = ep.episode
        world, trans = self.world, self.trans
        actions, observations = ep.by_step()
        steps = ep.recorded_steps
        if steps is None:
            ended = [k for k, o in observations.items() if o.ended]
            steps = min(ended) if ended else None
        last = steps if steps is not None else max(list(actions) + list(observations) + [0])
        learner = self.learner
        learner.begin_episode(n, guided)
        order = order if order is not None else tuple(range(len(self.cfg.advisor_list)))
        inv_temp = inverse_temperature(n, self.cfg.learner.beta)
        alpha, gamma = self.cfg.learner.alpha, self.cfg.learner.gamma
        start = world.index(world.start)
        state: int | None = start
        rebuilt = 0
        if 0 in observations:
            want = protocol.observation(n, 0, world.start)
            if observations[0] != want and self.depart(
                    'simulator transition', f'the reset observation is '
                    f'{observations[0].describe()}, but the start cell is '
                    f'{list(world.start)}', n, 0):
                return True
        for k in range(1, last + 1):
            t = k - 1
            obs, act = observations.get(k), actions.get(k)
            if state is None:
                if obs is not None:
                    state = world.index(obs.cell)
                continue
            a = act.move if act is not None else None
            if a is not None and not 0 <= a < 6:
                if self.depart('learner', f'move {a} is not one of the six moves', n, t):
                    return True
                a = None
            if a is None and obs is not None and not self.q_lost:
                a = self.rebuild(ep, t, state, obs, guided, order, inv_temp)
                if a is not None:
                    rebuilt += 1
            if obs is None or a is None:
                self.lose_learner(f'episode {n}')
                state = world.index(obs.cell) if obs is not None else None
                continue
            want_obs = _want_obs(trans, world, n, t, state, a)
            if act is not None:
                self.counts['transitions'] += 1
                if obs != want_obs and self.depart(
                        'simulator transition', f'move {a} from {list(world.cell(state))}: '
                        f'the observation is {obs.describe()}, but the world gives '
                        f'{want_obs.describe()}', n, t):
                    return True
            if not self.q_lost:
                if learner.budgeted and self.helped(ep, t, state, a, inv_temp):
                    learner.budget_left -= 1
                q_update(self.q, state, a, obs.reward, world.index(obs.cell), obs.is_terminal,
                         alpha, gamma)
            state = world.index(obs.cell)
        if steps is None:
            self.lose_learner(f'episode {n}')
        if rebuilt:
            self.rebuilt[n] = rebuilt
        return False

    def own(self, state: int, n: int, t: int, inv_temp: float) -> int:
        """The learner's own Boltzmann choice at step ``t`` (eqs. 6-7, the seed's draw)."""
        return softmax_choice(self.q[state], inv_temp, rng.uniform(self.key, n, t))

    def asks(self, ep: Episode, t: int, state: int) -> bool:
        """Whether the learner's rule makes step ``t`` a request (as in check_moves)."""
        learner = self.learner
        if learner.watches:
            calls = ep.calls.get(t, [])
            importance = calls[0].importance if calls else None
            return importance is not None and learner.wants_advice(state, importance)
        return learner.wants_advice(state)

    def helped(self, ep: Episode, t: int, state: int, a: int, inv_temp: float) -> bool:
        """Whether move ``a`` of step ``t`` was advice the learner executed."""
        if not self.asks(ep, t, state):
            return False
        answer = ep.answer(t)
        if answer is None or answer.move != a:
            return False
        own = self.own(state, ep.episode, t, inv_temp)
        return not (methods.method(self.cfg.method.method).corrects_mistakes and own == a)

    def rebuild(self, ep: Episode, t: int, state: int, obs: Any, guided: bool,
                order: tuple[int, ...], inv_temp: float) -> int | None:
        """The unrecorded move of step ``t`` (from ``state``) that gave observation ``obs``,
        or None if the bag does not tell (see the module docstring)."""
        n = ep.episode
        candidates = [a for a in range(6)
                      if _want_obs(self.trans, self.world, n, t, state, a) == obs]
        if len(candidates) <= 1:
            return candidates[0] if candidates else None
        own = self.own(state, n, t, inv_temp)
        asks = self.asks(ep, t, state)
        if asks and not self.run.has_advice_events:
            return None  # advice may have been taken: which move is unknown
        answer = ep.answer(t) if asks else None
        move = answer.move if answer is not None else own
        return move if move in candidates else None

    def check_configuration(self) -> bool:
        run = self.run
        if run.env != self.cfg.env:
            diff = ', '.join(f'{k} {getattr(run.env, k)!r} vs {getattr(self.cfg.env, k)!r}'
                             for k in run.env.to_mapping()
                             if getattr(run.env, k) != getattr(self.cfg.env, k))
            if self.depart('configuration', 'the simulator ran other rules than the '
                           f'session_config (world message vs session_config: {diff})'):
                return True
        if self.world is not run.world:
            mine, theirs = self.world.to_mapping(), run.world.to_mapping()
            keys = [k for k in mine if k not in ('name', 'generator') and mine[k] != theirs[k]]
            if keys and self.depart('configuration', 'the recorded world differs from '
                                    f'{self.world.source or self.world.name} in '
                                    f'{", ".join(keys)}'):
                return True
        return False

    def check_episode(self, ep: Episode, sup: Supervisor) -> bool:
        n = ep.episode
        rec = ep.decision or {}
        got_mode = _i(rec, 'mode')
        if not self.sup_lost and self.check_decision(n, rec, sup):
            return True
        guided = got_mode == MODE_GUIDED   # the learner runs the decision it received
        order = recorded_order(rec)
        stop, tally = self.check_moves(ep, guided, order if order is not None else tuple(
            range(len(self.cfg.advisor_list))))
        if stop:
            return True
        if self.check_summary(ep, tally, got_mode):
            return True
        s = ep.summary or {}
        if not self.run.has_advice_events and self.learner.budgeted:
            self.learner.budget_left -= _i(s, 'helped') or 0
        helped_by = ep.helped_counts(len(self.cfg.advisor_list))
        if not self.sup_lost:
            sup.record(_i(s, 'steps') or 0, s.get('reached', '').lower() == 'true',
                       sum(helped_by), helped_by)
        return False

    def check_decision(self, n: int, rec: dict[str, str], sup: Supervisor) -> bool:
        """The recorded decision of episode ``n`` against the rules; True to stop."""
        recorded = self.run.decisions.get(n, [])
        expected = sup.decide()
        self.counts['decisions'] += 1
        # A restarted supervisor decides the episodes again from the replayed summaries: the
        # same decision from another process (``instance``) is not a second decision, nor one
        # that names the session the supervisor learned of meanwhile (``session``).
        if len({tuple(sorted((k, v) for k, v in d.items() if k not in ('instance', 'session')))
                for d in recorded}) > 1:
            if self.depart('supervisor decision', f'{len(recorded)} different decisions '
                           'recorded for this episode', n):
                return True
        got_mode = _i(rec, 'mode')
        if got_mode != expected.mode:
            name = MODE_NAMES[got_mode] if got_mode is not None and 0 <= got_mode < len(
                MODE_NAMES) else repr(rec.get('mode'))
            if self.depart('supervisor decision', f'recorded mode {name}, but the rules give '
                           f'{expected.mode_name}: {explain(expected, sup)}', n):
                return True
        else:
            for key, want in (('ir', expected.ir), ('t_c', expected.t_c),
                              ('t_p', expected.t_p)):
                if not _same(get_float(rec, key), want):
                    if self.depart('supervisor decision', f'recorded {key.upper()} '
                                   f'{rec.get(key)}, but eq. 1 over the recorded results gives'
                                   f' {_num(want)}', n):
                        return True
            if _i(rec, 'ml') != expected.ml:
                if self.depart('supervisor decision', f'recorded ML {rec.get("ml")}, but '
                               f'eq. 3 over the recorded results gives {expected.ml}', n):
                    return True
            order = recorded_order(rec)
            if order is not None and order != expected.order:
                if self.depart('supervisor decision', f'recorded ranking {list(order)}, but '
                               "the advisors' assessments give "
                               f'{list(expected.order)}', n):
                    return True
        return False

    def check_moves(self, ep: Episode, guided: bool, order: tuple[int, ...]
                    ) -> tuple[bool, dict[str, Any]]:
        """Every move of a complete episode: the protocol, the learner's rules, the world's
        answer, then the Q update from what the learner observed; (stop, the tally the
        summary is checked against)."""
        n = ep.episode
        tally: dict[str, Any] = {'steps': 0, 'reached': False, 'helped': 0, 'requests': 0,
                                 'unavailable': 0, 'helped_by': [0] * len(self.cfg.advisor_list)}
        self.learner.begin_episode(n, guided)
        actions = [Action.of(a) for a in ep.actions]
        observations = [Observation.of(o) for o in ep.observations]
        if len(actions) != len(observations):
            if self.depart('protocol', f'{len(actions)} actions but {len(observations)} '
                           'observations (the simulator answers each action once)', n):
                return True, tally
        step = _Step(n, 0, self.trans.start, 0, guided, order,
                     inverse_temperature(n, self.cfg.learner.beta))
        ended = False
        for i, (act, obs) in enumerate(zip(actions, observations)):
            if i == 0:
                if self.check_reset(n, act, obs):
                    return True, tally
                step.state = self.world.index(self.world.start)
                continue
            step.t = i - 1
            verdict = self.check_action(n, step.t, act, ended)
            if verdict == _STOP:
                return True, tally
            if verdict == _SKIP:
                break
            step.a = act.move
            if self.q_lost:
                self.unchecked_moves += 1  # the learner's Q table is unknown
            elif self.check_learner(ep, step, tally):
                return True, tally
            if self.check_transition(step, obs):
                return True, tally
            self.observe(step, obs, tally)
            ended = obs.ended
        return False, tally

    def check_reset(self, n: int, act: Action, obs: Observation) -> bool:
        """The episode's first action is the reset, answered by the start cell."""
        want = Action(n, 0, RESET)
        if act != want:
            if self.depart('protocol', f'the episode starts with action {list(act)}, not the '
                           f'reset {list(want)}', n, 0):
                return True
        start = protocol.observation(n, 0, self.world.start)
        if obs != start:
            if self.depart('simulator transition', f'the reset observation is '
                           f'{obs.describe()}, but the start cell is {list(self.world.start)} '
                           f'(expected {start.describe()})', n, 0):
                return True
        return False

    def check_action(self, n: int, t: int, act: Action, ended: bool) -> str:
        """A move's action in the protocol: _STOP (the audit stops), _SKIP (the episode's
        other moves are not checked) or '' (go on)."""
        if ended:
            if self.depart('protocol', f'action {list(act)} after the move that ended the '
                           'episode', n, t):
                return _STOP
            return _SKIP
        if act.step != t or act.episode != n:
            if self.depart('protocol', f'action {list(act)} out of order (expected episode '
                           f'{n}, step {t})', n, t):
                return _STOP
        if not 0 <= act.move < protocol.N_MOVES:
            if self.depart('learner', f'move {act.move} is not one of the six moves', n, t):
                return _STOP
            return _SKIP
        return ''

    def request_test(self, calls: list, state: int, guided: bool) -> tuple[bool, str]:
        """(whether the learner's rule makes this step a request, the rule in words)."""
        learner = self.learner
        if learner.watches:
            # The teacher watches every step; its importance decides (Learner rule).
            importance = calls[0].importance if calls else None
            should_ask = importance is not None and learner.wants_advice(state, importance)
            return should_ask, (f'teacher importance {importance!r} vs '
                                f'{self.cfg.method.importance:g}, budget left '
                                f'{learner.budget_left}')
        return learner.wants_advice(state), _why(
            self.cfg.method.method, guided, row_width(self.q[state]), self.cfg.method.psi,
            learner.budget_left)

    def check_learner(self, ep: Episode, step: _Step, tally: dict[str, Any]) -> bool:
        """Whether the learner asked as its rule says and moved as it must (the advice or its
        own Boltzmann choice); True to stop."""
        n, t, a = step.n, step.t, step.a
        calls = ep.calls.get(t, [])
        should_ask, why = self.request_test(calls, step.state, step.guided)
        own = self.own(step.state, n, t, step.inv_temp)
        if not self.run.has_advice_events:
            if should_ask or self.learner.watches:
                # Without the events the teacher's importance and the budget spent are
                # unknown: such steps are not checked (the budget follows the summaries).
                self.unchecked_moves += 1
                return False
            self.counts['own_moves'] += 1
            return a != own and self.depart('learner', f"move {a}, but the learner's own "
                                            f'Boltzmann choice (eqs. 6-7) is {own}', n, t)
        if self.check_calls(step, calls, should_ask, why):
            return True
        answer = ep.answer(t) if should_ask else None
        if should_ask:
            tally['requests'] += 1
        return self.check_move(step, answer, should_ask, own, tally)

    def check_calls(self, step: _Step, calls: list, should_ask: bool, why: str) -> bool:
        """The advice calls of a step: made when the rule says, for the robot's cell, down
        the decision's ranking; True to stop."""
        n, t, world = step.n, step.t, self.world
        watching = self.learner.watches
        self.counts['asks'] += 1
        if watching and not calls:
            if self.depart('learner', f'no call to the teacher, but method '
                           f'{self.cfg.method.method} shows it every state while the budget '
                           'lasts', n, t):
                return True
        asked = bool(calls) if not watching else should_ask
        if asked != should_ask:
            verb = 'asked for advice' if asked else 'did not ask for advice'
            if self.depart('learner', f'the learner {verb}, but its test says '
                           f'{"ask" if should_ask else "do not ask"} ({why})', n, t):
                return True
        for c in calls:
            if c.cell != world.cell(step.state):
                if self.depart('learner', f'advice requested for cell {list(c.cell)}, but the '
                               f'robot is at {list(world.cell(step.state))}', n, t):
                    return True
        if not watching and calls and not _follows_ranking(calls, step.order):
            if self.depart('learner', 'advisors called in the order '
                           f'{[c.advisor for c in calls]}, but the ranking is '
                           f'{list(step.order)} and the next is called only when one has no '
                           'advice', n, t):
                return True
        return False

    def check_move(self, step: _Step, answer: Any, should_ask: bool, own: int,
                   tally: dict[str, Any]) -> bool:
        """The move against the advice received (``answer``) or the learner's own choice;
        True to stop."""
        n, t, a = step.n, step.t, step.a
        advice = answer.move if answer is not None else None
        if advice is not None and methods.method(self.cfg.method.method).corrects_mistakes \
                and own == advice:
            # Mistake correcting: the teacher agreed with the learner, no correction.
            self.counts['own_moves'] += 1
            return a != own and self.depart('learner', f"move {a}, but the learner's own "
                                            f'choice {own} needed no correction', n, t)
        if advice is not None and a == advice:
            tally['helped'] += 1
            tally['helped_by'][answer.advisor] += 1
            if self.learner.budgeted:
                self.learner.budget_left -= 1
            self.counts['advised_moves'] += 1
            return False
        if should_ask:
            tally['unavailable'] += 1
        self.counts['own_moves'] += 1
        if a == own:
            return False
        text = f'the advice was {advice}, and ' if advice is not None else ''
        return self.depart('learner', f"move {a}: {text}the learner's own Boltzmann choice "
                           f"(eqs. 6-7, T = 1/{n}^beta, the seed's draw) is {own}", n, t)

    def check_transition(self, step: _Step, obs: Observation) -> bool:
        """The simulator's observation against the world's answer to (state, move)."""
        want = _want_obs(self.trans, self.world, step.n, step.t, step.state, step.a)
        self.counts['transitions'] += 1
        return obs != want and self.depart(
            'simulator transition', f'move {step.a} from {list(self.world.cell(step.state))}: '
            f'the observation is {obs.describe()}, but the world gives {want.describe()}',
            step.n, step.t)

    def observe(self, step: _Step, obs: Observation, tally: dict[str, Any]) -> None:
        """The learner's Q update from what it observed; the step moves on."""
        s_obs = self.world.index(obs.cell)
        q_update(self.q, step.state, step.a, obs.reward, s_obs, obs.is_terminal,
                 self.cfg.learner.alpha, self.cfg.learner.gamma)
        tally['steps'] = step.t + 1
        tally['reached'] = int(obs.event) == EVENT_GOAL
        step.state = s_obs

    def check_summary(self, ep: Episode, tally: dict[str, Any], mode: int | None) -> bool:
        n = ep.episode
        s = ep.summary or {}
        self.counts['summaries'] += 1
        if len({tuple(sorted(x.items())) for x in self.run.summaries.get(n, [])}) > 1:
            if self.depart('episode summary', 'several different summaries recorded', n):
                return True
        got: dict[str, Any] = {
            'steps': _i(s, 'steps'), 'reached': s.get('reached', '').lower() == 'true',
            'mode': _i(s, 'mode'), 'helped': _i(s, 'helped'),
            'requests': _i(s, 'requests'), 'unavailable': _i(s, 'unavailable')}
        want: dict[str, Any] = {'steps': tally['steps'], 'reached': tally['reached'],
                                'mode': mode}
        if self.run.has_advice_events and not self.q_lost:
            want.update(helped=tally['helped'], requests=tally['requests'],
                        unavailable=tally['unavailable'])
            got['helped_by'] = list(ep.helped_counts(len(self.cfg.advisor_list)))
            want['helped_by'] = tally['helped_by']
        bad = [f'{k} {got[k]!r}, expected {v!r}' for k, v in want.items() if got[k] != v]
        # Mistake correcting: a request the teacher agreed with is neither helped nor
        # unavailable.
        exact = not methods.method(self.cfg.method.method).corrects_mistakes
        if got['helped'] is not None and got['requests'] is not None and \
                got['unavailable'] is not None and (
                    got['helped'] + got['unavailable'] != got['requests'] if exact
                    else got['helped'] + got['unavailable'] > got['requests']):
            bad.append('helped + unavailable != requests' if exact
                       else 'helped + unavailable > requests')
        return bool(bad) and self.depart('episode summary', 'the summary says '
                                         + '; '.join(bad) + ' (from the recorded decision, '
                                         'moves and advice calls)', n)

    def check_final(self, sup: Supervisor) -> None:
        status = self.run.final_status
        if status is None or not self.run.complete:
            return
        for key, want in (('rejected_at', sup.rejected_at), ('converged_at', sup.converged_at)):
            got = _i(status, key)
            if got is not None and got != want:
                if self.depart('final status', f'the supervisor reports {key} {got}, the rules '
                               f'give {want}'):
                    return

    def add_notes(self) -> None:
        notes = self.result.notes
        run = self.run
        notes.append('session_config agrees with ' + ', '.join(checked(run)))
        if self.world is run.world:
            notes.append(f'transitions computed from the world recorded in the bag '
                         f'({run.world.name})')
        if not run.has_advice_events:
            notes.append('no request_advice/_service_event topic: advice requests not '
                         f'checked; {self.unchecked_moves} moves on which the learner may '
                         'have asked were not checked')
        elif methods.method(self.cfg.method.method).asks:
            notes.append(self.advisor_note())
        for n, k in sorted(self.rebuilt.items()):
            notes.append(f'episode {n}: {k} unrecorded action{"s" if k != 1 else ""} rebuilt '
                         "from the recorded observations (the learner's Q table replayed "
                         'through them)')
        if self.q_lost and self.result.partly:
            notes.append(f"the learner's moves are not checked after {self.q_lost}: the bag "
                         'does not tell all its transitions, so its Q table is unknown')
        if self.sup_lost and self.result.partly:
            notes.append(f"the supervisor's decisions are not checked after {self.sup_lost}: "
                         "the bag does not tell its result, so the supervisor's state is "
                         'unknown')
        if not run.complete:
            notes.append(f'audited the {len(run.episodes)} complete episodes of '
                         f'{self.cfg.episodes}' + (f'; {run.missing_text()}'
                                                   if run.missing_text() else ''))

    def advisor_note(self) -> str:
        from ccrl_ros.core.advisor import SimulatedAdvisor
        answers = [c for ep in self.run.episodes for cs in ep.calls.values() for c in cs
                   if c.replied]
        if not answers:
            return 'no advice was asked for'
        cfg = self.cfg
        advisors = [SimulatedAdvisor.build(self.trans, a, cfg.seed, episodes=cfg.episodes,
                                           index=i) for i, a in enumerate(cfg.advisor_list)]
        same = sum(1 for c in answers if c.advisor < len(advisors) and advisors[
            c.advisor].advise(self.world.index(c.cell), c.episode, c.step) == c.move)
        who = 'the simulated advisor' + ('s' if len(advisors) > 1 else '') + ' (' + '; '.join(
            f'{a.model} tau {a.tau:g}, {a.view} view' for a in cfg.advisor_list) + ')'
        if same == len(answers):
            return f'all {len(answers)} advice replies are those of {who}'
        return f'{len(answers) - same} of {len(answers)} advice replies differ from {who} ' \
               '(a person or another advisor; the advisor is not part of the audit)'


def _follows_ranking(calls: list, order: tuple[int, ...]) -> bool:
    """Whether the calls of one step went down the ranking: each to an advisor further down
    ``order`` than the one before (an advisor without a server is skipped, but its request id
    is used: the gap in the ids must equal the advisors skipped), and the next only after one
    without advice."""
    pos, prev_rid = 0, None
    for c in calls:
        if c.advisor not in order[pos:]:
            return False
        k = order.index(c.advisor, pos)
        if prev_rid is not None and c.request_id - prev_rid - 1 != k - pos:
            return False
        pos, prev_rid = k + 1, c.request_id
    return all(c.move is None for c in calls[:-1])


def _why(method: str, guided: bool, width: float, psi: float, budget_left: int) -> str:
    """The request test of ``method`` in words (for a departure message)."""
    traits = methods.method(method)
    if traits.budgeted:
        return f'method {method}, max Q - min Q = {width!r}, budget left {budget_left}'
    if traits.request == methods.WIDTH:
        return f'max Q - min Q = {width!r} vs Psi {psi:g}'
    if traits.request == methods.GUIDED:
        return 'guided episode' if guided else 'not guided'
    if traits.request == methods.GUIDED_WIDTH:
        return f'guided, max Q - min Q = {width!r} vs Psi {psi:g}' if guided else 'not guided'
    return f'method {method}'


def _want_obs(trans: Any, world: GridWorld, n: int, t: int, state: int, a: int
              ) -> Observation:
    """The observation the world gives for move ``a`` of step ``t`` from ``state``."""
    s2 = int(trans.next_state[state, a])
    terminal = bool(trans.terminal[state, a])
    return protocol.observation(n, t + 1, world.cell(s2), float(trans.reward[state, a]),
                                int(trans.event[state, a]), terminal,
                                terminal or t + 1 >= trans.max_steps)


def audit_run(run: RecordedRun, world: GridWorld | None = None, limit: int = 1) -> AuditResult:
    """Audit a loaded run; stop after ``limit`` departures."""
    return _Audit(run, world or run.world, max(1, limit)).run_all()


def audit(path: Path | str, world: str | None = None, namespace: str | None = None,
          limit: int = 1) -> AuditResult:
    """Load the bag at ``path`` and audit it (``world``: a world name or file instead of the
    world recorded in the bag)."""
    run = load_run(path, namespace=namespace)
    grid = load_world(world) if world else None
    return audit_run(run, grid, limit)
