"""The advisor node: the simulated advisor of paper III.B serving ``request_advice``.

It builds a :class:`~ccrl_ros.core.advisor.SimulatedAdvisor` (softmax over Q* at
``advisor.tau`` or another advisor model, full or limited view) for the world, rules and
``seed`` of its parameters; its answer is a pure function of (seed, episode, step, cell), so
it gives exactly the reference session's advice whatever the timing. With several advisors,
node ``index`` i answers as the session's advisor i on ``advisor_<i>/request_advice``. A
request carrying the learner's ``seed`` (a fleet sharing one advisor) is answered with that
session's streams. The request and reply: msg_docs/request_advice.md (encoded by
``ccrl_ros/protocol/``); a bad request is answered with a failure, never a crash.
"""
from __future__ import annotations

import sys
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import parameter_value_to_python
from rclpy.service_introspection import ServiceIntrospectionState

from ccrl_ros import fields, protocol
from ccrl_ros.core.advisor import SimulatedAdvisor
from ccrl_ros.core.world import GridWorld, load_world, optimal_q
from ccrl_ros.errors import AdviceError, ConfigError
from ccrl_ros.nodes import common

SECTIONS = ('world', 'seed', 'episodes', 'env', 'advisor', 'advisors')
EXTRAS = {
    'index': (0, fields.number(
        "Which of the session's advisors this node is (0 .. n_advisors-1): its section "
        '(advisor, advisor_1, ...), its random streams and its service advisor_<index>/'
        'request_advice (with one advisor: request_advice).', 0, 3, integer=True)),
}
SEED_CACHE = 4096
"""Advisors kept for request seeds (one per robot of a fleet)."""


def parse_request(request: Any, world: GridWorld) -> dict[str, Any]:
    """The request's fields checked (:func:`ccrl_ros.protocol.check_request`) and the state of
    its cell (``state``); AdviceError names the first bad field."""
    fields: dict[str, Any] = {}
    for p in request.parameters:
        try:
            fields[p.name] = parameter_value_to_python(p.value)
        except Exception:  # noqa: BLE001 - an unknown parameter type is a bad field
            raise AdviceError(f'{p.name}: unreadable value') from None
    fields = protocol.check_request(fields, world.size)
    fields['state'] = world.index(protocol.request_cell(fields))
    return fields


def request_id_of(request: Any) -> int:
    """The request id of a request, even a malformed one (0 if it has none)."""
    for p in request.parameters:
        if p.name == 'request_id':
            try:
                value = parameter_value_to_python(p.value)
            except Exception:  # noqa: BLE001
                return 0
            return value if isinstance(value, int) and not isinstance(value, bool) else 0
    return 0


def refuse_bad_request(request: Any, response: Any, err: AdviceError) -> Any:
    """``response`` as the reply to a malformed request: one failed result naming the field
    (msg_docs/request_advice.md, "bad request"); shared by every advisor node."""
    response.results = [SetParametersResult(
        successful=False,
        reason=protocol.advice_reason(request_id_of(request), protocol.bad_request(err)))]
    return response


class AdvisorNode(common.CcrlNode):
    def __init__(self) -> None:
        super().__init__('advisor')
        cfg = common.declare_session(self, SECTIONS)
        self.index = common.declare_extras(self, EXTRAS)['index']
        advisors = cfg.advisor_list
        if self.index >= len(advisors):
            raise ConfigError('index', f'got {self.index}, allowed an integer in '
                              f'[0, {len(advisors) - 1}] (the session has n_advisors '
                              f'{len(advisors)})')
        self.world = load_world(cfg.world)
        trans = self.world.compile(cfg.env)
        self.cfg = cfg
        self.acfg = advisors[self.index]
        self.trans = trans
        self.q_star = optimal_q(trans, self.acfg.gamma)
        self.advisor = self.build(cfg.seed)
        self.service = protocol.advice_service(self.index, len(advisors))
        self.srv = self.create_service(SetParameters, self.service, self.on_request,
                                       qos_profile=common.ADVICE)
        self.srv.configure_introspection(self.get_clock(), common.INTROSPECTION,
                                         ServiceIntrospectionState.CONTENTS)
        self.answered = self.refused = 0
        self.advisor_seed = cfg.seed
        self.by_seed: dict[int, SimulatedAdvisor] = {cfg.seed: self.advisor}
        a = self.acfg
        self.get_logger().info(protocol.advisor_ready_line(self.index, self.srv.srv_name, a,
                                                           cfg.seed, self.world.name))
        self.watch_session()  # exits 0 when the learner's session is over

    def build(self, seed: int) -> SimulatedAdvisor:
        """This node's advisor for a session ``seed`` (its streams depend on seed and index)."""
        return SimulatedAdvisor.build(self.trans, self.acfg, seed, q_star=self.q_star,
                                      episodes=self.cfg.episodes, index=self.index)

    def on_request(self, request: Any, response: Any) -> Any:
        try:
            f = parse_request(request, self.world)
        except AdviceError as err:
            self.refused += 1
            self.get_logger().warning(f'bad advice request refused: {err}',
                                      throttle_duration_sec=1.0)
            refuse_bad_request(request, response, err)
            return response
        advisor = self.advisor_for(f.get('seed'))
        move = advisor.advise(f['state'], f['episode'], f['step'])
        importance = advisor.importance(f['state'])
        if move is None:
            text = protocol.no_advice(protocol.OUTSIDE_VIEW)
        else:
            self.answered += 1
            text = protocol.advice_text(move)
        response.results = [SetParametersResult(
            successful=move is not None, reason=protocol.with_importance(
                protocol.advice_reason(f['request_id'], text), importance))]
        return response

    def advisor_for(self, seed: int | None) -> SimulatedAdvisor:
        if seed is None:
            return self.advisor
        advisor = self.by_seed.get(seed)
        if advisor is None:
            if len(self.by_seed) >= SEED_CACHE:
                self.by_seed = {self.advisor_seed: self.advisor}
            advisor = self.build(seed)
            self.by_seed[seed] = advisor
        return advisor

    def on_exit(self) -> None:
        self.get_logger().info(f'advisor {self.index} done: {self.answered} answers, '
                               f'{self.refused} bad requests')


def main(args: list[str] | None = None) -> None:
    sys.exit(common.run_node('advisor', AdvisorNode, args, help_text=lambda: common.usage(
        'advisor', __doc__, common.node_parameters(SECTIONS, EXTRAS))))


if __name__ == '__main__':
    main()
