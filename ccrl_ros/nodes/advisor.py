"""The advisor node: the simulated advisor of paper III.B serving ``request_advice``.

It builds :class:`~ccrl_ros.core.advisor.SimulatedAdvisor` (softmax over Q* at ``advisor.tau``,
full or limited view) for the world and rules of its parameters and the session ``seed``. Its
answer is a pure function of (seed, episode, step, cell), so it gives exactly the reference
session's advice whatever the timing.

Service ``request_advice`` (rcl_interfaces/srv/SetParameters, see msg_docs/request_advice.md):
the request's named parameters are episode, step, x, y, z, requester, request_id and, optional,
seed (the requesting learner's session seed: a fleet of robots with seeds of their own shares
one advisor, and each still gets its reference session's advice; without it the node's
``seed`` parameter is used); the reply
holds one SetParametersResult, ``successful`` true with reason ``request_id=<id> action=<k>``,
or false with reason ``request_id=<id> <why>`` (outside the field of view, or a malformed
request: a missing or mistyped field, a cell outside the grid). A bad request never kills the
node. Introspection is on, so every request and reply lands in the bag as
``request_advice/_service_event``.
"""
from __future__ import annotations

import dataclasses
import sys
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import parameter_value_to_python
from rclpy.service_introspection import ServiceIntrospectionState

from ccrl_ros.core import rng
from ccrl_ros.core.advisor import SimulatedAdvisor
from ccrl_ros.core.world import GridWorld, load_world, optimal_q
from ccrl_ros.errors import AdviceError
from ccrl_ros.nodes import common

SECTIONS = ('world', 'seed', 'env', 'advisor')
MAX_NAME = 256
"""Longest requester name accepted."""
SEED_CACHE = 4096
"""Advisors kept for request seeds (one per robot of a fleet)."""


def parse_request(request: Any, world: GridWorld) -> dict[str, Any]:
    """The request's fields, checked; AdviceError names the first bad one."""
    fields: dict[str, Any] = {}
    for p in request.parameters:
        try:
            fields[p.name] = parameter_value_to_python(p.value)
        except Exception:  # noqa: BLE001 - an unknown parameter type is a bad field
            raise AdviceError(f'{p.name}: unreadable value') from None
    for name in ('episode', 'step', 'x', 'y', 'z'):
        value = fields.get(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise AdviceError(f'{name}: got {value!r}, expected an integer')
    if fields['episode'] < 1 or fields['step'] < 0:
        raise AdviceError(f'episode {fields["episode"]}, step {fields["step"]}: expected '
                          'episode >= 1 and step >= 0')
    cell = (fields['x'], fields['y'], fields['z'])
    if not world.inside(cell):
        raise AdviceError(f'cell {list(cell)} is outside the grid [0, {world.size - 1}]^3')
    rid = fields.get('request_id', 0)
    if isinstance(rid, bool) or not isinstance(rid, int):
        raise AdviceError(f'request_id: got {rid!r}, expected an integer')
    fields['request_id'] = rid
    requester = fields.get('requester', '')
    if not isinstance(requester, str) or len(requester) > MAX_NAME:
        raise AdviceError(f'requester: got {str(requester)[:40]!r}, expected a name of at most '
                          f'{MAX_NAME} characters')
    seed = fields.get('seed')
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                             or not 0 <= seed < 2 ** 63):
        raise AdviceError(f'seed: got {seed!r}, expected an integer in [0, 2^63)')
    fields['state'] = world.index(cell)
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


class AdvisorNode(common.CcrlNode):
    def __init__(self) -> None:
        super().__init__('advisor')
        cfg = common.declare_session(self, SECTIONS)
        self.world = load_world(cfg.world)
        trans = self.world.compile(cfg.env)
        self.advisor = SimulatedAdvisor.build(trans, cfg.advisor, cfg.seed,
                                              q_star=optimal_q(trans, cfg.advisor.gamma))
        self.srv = self.create_service(SetParameters, common.REQUEST_ADVICE, self.on_request,
                                       qos_profile=common.ADVICE)
        self.srv.configure_introspection(self.get_clock(), common.INTROSPECTION,
                                         ServiceIntrospectionState.CONTENTS)
        self.answered = self.refused = 0
        self.advisor_seed = cfg.seed
        self.by_seed: dict[int, SimulatedAdvisor] = {cfg.seed: self.advisor}
        self.get_logger().info(f'advisor ready: tau={cfg.advisor.tau:g}, view={cfg.advisor.view}'
                               f', seed {cfg.seed}, world {self.world.name}')

    def on_request(self, request: Any, response: Any) -> Any:
        try:
            f = parse_request(request, self.world)
        except AdviceError as err:
            self.refused += 1
            self.get_logger().warning(f'bad advice request refused: {err}',
                                      throttle_duration_sec=1.0)
            response.results = [SetParametersResult(
                successful=False, reason=common.advice_reason(request_id_of(request),
                                                              f'bad request: {err}'))]
            return response
        move = self.advisor_for(f.get('seed')).advise(f['state'], f['episode'], f['step'])
        if move is None:
            response.results = [SetParametersResult(
                successful=False, reason=common.advice_reason(
                    f['request_id'], 'no advice: the robot is outside the field of view'))]
        else:
            self.answered += 1
            response.results = [SetParametersResult(
                successful=True, reason=common.advice_reason(f['request_id'],
                                                             f'action={move}'))]
        return response

    def advisor_for(self, seed: int | None) -> SimulatedAdvisor:
        if seed is None:
            return self.advisor
        advisor = self.by_seed.get(seed)
        if advisor is None:
            if len(self.by_seed) >= SEED_CACHE:
                self.by_seed = {self.advisor_seed: self.advisor}
            advisor = dataclasses.replace(self.advisor,
                                          key=rng.stream_key(seed, rng.STREAM_ADVISOR))
            self.by_seed[seed] = advisor
        return advisor

    def on_exit(self) -> None:
        self.get_logger().info(f'advisor done: {self.answered} answers, {self.refused} bad '
                               'requests')


def main(args: list[str] | None = None) -> None:
    sys.exit(common.run_node('advisor', AdvisorNode, args))


if __name__ == '__main__':
    main()
