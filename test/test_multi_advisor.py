"""Several advisors (SessionConfig.advisors): selection, per-advisor assessment, behaviour."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from ccrl_ros.config import AdvisorConfig, MethodConfig, SessionConfig
from ccrl_ros.core import rng
from ccrl_ros.core.advisor import STREAM_ADVISOR_AUX, SimulatedAdvisor, pick_advisor
from ccrl_ros.core.selftests import MODE_GUIDED, MODE_REJECTED, Supervisor
from ccrl_ros.core.world import load_world, optimal_q
from ccrl_ros.engine.batch import WorldCache, run_batch
from ccrl_ros.errors import ConfigError

EXPERT_IN_VIEW = AdvisorConfig(tau=0.01, view='limited')
NOVICE = AdvisorConfig(tau=1.0, view='full')


def _warm(sup: Supervisor, n: int = 4, cost: int = 100) -> None:
    for _ in range(n):
        sup.decide()
        sup.record(cost, True, 0, (0,) * sup.n_advisors)


def test_count_ranking_refusal_and_rejection() -> None:
    """Omega = 0: each advisor is refused after its own first mislead; the episode is
    rejected only once both are."""
    sup = Supervisor(MethodConfig(lam=0.9, k=2, omega=0.0, convergence='off'), 200,
                     n_advisors=2)
    _warm(sup)
    d = sup.decide()
    assert d.mode == MODE_GUIDED and d.order == (0, 1)      # tie (ML 0, 0): lower index
    sup.record(150, True, 10, (7, 3))                       # advisor 0 gave most: charged
    assert sup.advisor_ml == [1, 0] and sup.ml == 1 and sup.rejected_at == 0
    d = sup.decide()
    assert d.mode == MODE_GUIDED and d.order == (1,)        # 0 refused (ML_0 = 1 > 0)
    sup.record(150, True, 5, (0, 5))                        # 150 > mean(100, 150) = 125
    assert sup.advisor_ml == [1, 1] and sup.rejected_at == 7
    d = sup.decide()
    assert d.mode == MODE_REJECTED and d.order == ()


def test_count_prefers_fewest_misleads_and_ties_go_to_ranked_first() -> None:
    sup = Supervisor(MethodConfig(lam=0.9, k=2, omega=5.0, convergence='off'), 200,
                     n_advisors=3)
    _warm(sup)
    sup.decide()
    sup.record(150, True, 6, (3, 3, 0))      # tie 3:3 -> order[0] = advisor 0 is charged
    assert sup.advisor_ml == [1, 0, 0]
    assert sup.decide().order == (1, 2, 0)
    sup.record(150, True, 4, (0, 1, 3))      # advisor 2 gave most
    assert sup.advisor_ml == [1, 0, 1]
    assert sup.decide().order == (1, 0, 2)


def test_trust_ranking_probe_and_hand_numbers() -> None:
    """Defaults a = b = 1, forgetting 0.9, threshold 0.25, probe every 3 episodes."""
    sup = Supervisor(MethodConfig(assessment='trust', lam=0.9, k=2, trust_probe=3,
                                  convergence='off'), 200, n_advisors=2)
    _warm(sup)
    assert sup.decide().order == (0, 1)                     # 0.5 = 0.5: lower index
    sup.record(150, True, 10, (10, 0))                      # misled: a0 = 0.9, b0 = 1.9
    assert sup.advisor_a[0] == 0.9 and sup.advisor_b[0] == 1.9
    assert sup.decide().order == (1, 0)                     # 0.5 > 0.321
    sup.record(90, True, 4, (0, 4))                         # 90 <= 125: good, a1 = 1.9
    assert math.isclose(sup.advisor_trust(1), 1.9 / 2.8)
    assert sup.decide().order == (1, 0)
    sup.record(200, False, 4, (4, 0))                       # misled, charged to 0 (most)
    assert math.isclose(sup.advisor_trust(0), 0.81 / 3.52)  # 0.23 < 0.25: distrusted
    assert sup.refused(0) and not sup.refused(1)
    assert sup.decide().order == (1,)                       # the distrusted one is not asked
    assert sup.trust_a == sup.advisor_a[0]                  # advisor 0 mirrors trust_a


def test_all_distrusted_rejects_then_probes_everyone() -> None:
    sup = Supervisor(MethodConfig(assessment='trust', lam=0.9, k=2, trust_probe=3,
                                  trust_threshold=0.6, convergence='off'), 200, n_advisors=2)
    _warm(sup)
    modes, orders = [], []
    for _ in range(4):                      # 0.5 < 0.6 for both: only probes are guided
        d = sup.decide()
        modes.append(d.mode)
        orders.append(d.order)
        sup.record(100, True, 0, (0, 0))
    # episode 5: a probe (last guided 0, 5 >= 3), 6-7 rejected, 8 the next probe
    assert modes == [MODE_GUIDED, MODE_REJECTED, MODE_REJECTED, MODE_GUIDED]
    assert orders == [(0, 1), (), (), (0, 1)] and sup.rejected_at == 6


def test_pick_advisor_falls_back_to_the_next_that_sees() -> None:
    world = load_world('I')
    trans = world.compile(SessionConfig().env)
    q = optimal_q(trans, 0.9)
    advisors = [SimulatedAdvisor.build(trans, EXPERT_IN_VIEW, 5, q_star=q, index=0),
                SimulatedAdvisor.build(trans, NOVICE, 5, q_star=q, index=1)]
    inside = int(np.flatnonzero(trans.in_view)[0])
    outside = int(np.flatnonzero(~trans.in_view)[0])
    assert pick_advisor((0, 1), advisors, inside) == 0
    assert pick_advisor((0, 1), advisors, outside) == 1     # the expert cannot see the robot
    assert pick_advisor((1, 0), advisors, inside) == 1
    assert pick_advisor((0,), advisors, outside) is None    # novice refused: unanswered
    assert advisors[0].key == rng.stream_key(5, rng.STREAM_ADVISOR)
    assert advisors[1].key == rng.stream_key(5, rng.advisor_stream(1))
    assert advisors[1].aux_key == rng.stream_key(5, rng.advisor_stream(1, STREAM_ADVISOR_AUX))


def test_stream_ids_are_distinct() -> None:
    ids = {rng.STREAM_LEARNER, rng.STREAM_SESSION}
    for i in range(4):
        for base in (rng.STREAM_ADVISOR, STREAM_ADVISOR_AUX):
            ids.add(rng.advisor_stream(i, base))
    assert len(ids) == 10
    assert rng.advisor_stream(0) == rng.STREAM_ADVISOR
    with pytest.raises(ValueError):
        rng.advisor_stream(-1)


def test_config() -> None:
    assert SessionConfig().advisors == () and SessionConfig().advisor_list == (AdvisorConfig(),)
    cfg = SessionConfig(advisors=(EXPERT_IN_VIEW, NOVICE))
    assert cfg.advisor == EXPERT_IN_VIEW and cfg.advisor_list == (EXPERT_IN_VIEW, NOVICE)
    mapping = {k: v for k, v in cfg.to_mapping().items() if k != 'advisor'}
    back = SessionConfig.from_mapping(mapping)
    assert back == cfg
    bad: list[tuple[dict[str, Any], str]] = [({'advisors': [{}] * 5}, 'at most 4'),
           ({'advisors': [{'gamma': 0.9}, {'gamma': 0.5}]}, 'same gamma'),
           ({'advisors': [{}, {}], 'method': {'method': 'early'}}, 'takes one advisor'),
           ({'advisors': [{}], 'advisor': {}}, 'not both'),
           ({'advisors': {'tau': 1}}, 'list of mappings'),
           ({'advisors': [{'tau': -1}]}, 'advisors[0].tau')]
    for data, text in bad:
        with pytest.raises(ConfigError) as err:
            SessionConfig.from_mapping(data)
        assert text in str(err.value) and '\n' not in str(err.value), str(err.value)


def test_single_advisor_list_is_the_default_session() -> None:
    """advisors = (advisor,) gives exactly the session of the plain advisor."""
    configs = [SessionConfig(episodes=60, seed=3, advisor=EXPERT_IN_VIEW),
               SessionConfig(episodes=60, seed=3, advisors=(EXPERT_IN_VIEW,))]
    res = run_batch(configs, keep_q=True)
    assert np.array_equal(res.steps[0], res.steps[1])
    assert res.q is not None and np.array_equal(res.q[0], res.q[1])


def test_expert_in_view_is_preferred_and_the_novice_refused() -> None:
    """An expert seeing the field of view and a random novice seeing everywhere (count,
    Omega = 5): the novice is refused in most sessions, the expert in few, and at the end
    the expert has fewer misleads, so it is ranked first."""
    configs = [SessionConfig(episodes=200, seed=rng.session_seed(2012, 0, i),
                             advisors=(EXPERT_IN_VIEW, NOVICE),
                             method=MethodConfig(method='ccrl', omega=5.0))
               for i in range(60)]
    res = run_batch(configs, cache=WorldCache())
    assert res.advisor_ml is not None and res.helped_by is not None
    novice_refused = np.mean(res.advisor_ml[:, 1] > 5)
    expert_refused = np.mean(res.advisor_ml[:, 0] > 5)
    assert novice_refused >= 0.8 and expert_refused <= 0.25, (novice_refused, expert_refused)
    assert np.mean(res.advisor_ml[:, 0] < res.advisor_ml[:, 1]) >= 0.8
    # once the novice is refused, only the expert advises
    late = res.helped_by[:, 150:, :].sum(axis=1)
    assert late[:, 1].sum() <= late[:, 0].sum()


def test_ros_parameters_spell_several_advisors_and_read_back() -> None:
    """A ROS parameter file cannot hold a list of mappings: n_advisors + advisor_<i>."""
    from ccrl_ros.config import from_parameters, to_parameters
    cfg = SessionConfig(advisors=(EXPERT_IN_VIEW, NOVICE, AdvisorConfig(model='reliable')),
                        method=MethodConfig(method='ccrl', omega=3.0))
    params = to_parameters(cfg)
    assert 'advisors' not in params and params['n_advisors'] == 3
    assert params['advisor'] == EXPERT_IN_VIEW.to_mapping()
    assert params['advisor_2']['model'] == 'reliable' and 'advisor_3' not in params
    assert from_parameters(params) == cfg
    # A node declares every section; those beyond n_advisors are ignored.
    assert from_parameters(dict(params, advisor_3={'tau': 5.0})) == cfg
    one = SessionConfig(advisor=NOVICE)
    assert to_parameters(one)['n_advisors'] == 1 and from_parameters(to_parameters(one)) == one
    with pytest.raises(ConfigError, match='n_advisors'):
        from_parameters(dict(params, n_advisors=5))


def test_launcher_starts_one_advisor_per_index_and_refuses_what_cannot_be_several(
        tmp_path) -> None:
    import yaml

    from ccrl_ros.launcher.system import load_system, node_params
    path = tmp_path / 'system.yaml'
    session = {'advisors': [EXPERT_IN_VIEW.to_mapping(), NOVICE.to_mapping()]}
    path.write_text(yaml.safe_dump({'session': session}))
    system = load_system(str(path))
    assert system.services() == ['/ccrl/advisor_0/request_advice',
                                 '/ccrl/advisor_1/request_advice']
    params = node_params(system, system.session, str(tmp_path))['/**']['ros__parameters']
    assert params['n_advisors'] == 2 and params['advisor_1']['tau'] == 1.0
    path.write_text(yaml.safe_dump({'session': session, 'robots': 2}))
    assert load_system(str(path)).services()[1] == '/fleet/advisor_1/request_advice'
    for extra, field in (({'advisor': 'teleop'}, 'advisor'),
                         ({'advisor_service': '/x/request_advice'}, 'advisor_service')):
        path.write_text(yaml.safe_dump(dict({'session': session}, **extra)))
        with pytest.raises(ConfigError, match=field) as err:
            load_system(str(path))
        assert '\n' not in str(err.value)


@pytest.mark.parametrize('node', ['learner', 'advisor', 'supervisor'])
def test_every_node_reads_a_session_of_several_advisors_from_its_parameters(node) -> None:
    """What each node declares (its SECTIONS) is enough to rebuild a valid session of two
    advisors that do not use the default gamma (the supervisor once declared advisor_1 but
    not advisor 0, and refused such a session)."""
    pytest.importorskip('rclpy')
    import importlib

    from ccrl_ros.config import from_parameters, to_parameters
    from ccrl_ros.nodes.common import config_fields
    sections = importlib.import_module(f'ccrl_ros.nodes.{node}').SECTIONS
    cfg = SessionConfig(advisors=(AdvisorConfig(tau=0.01, view='limited', gamma=0.95),
                                  AdvisorConfig(tau=1.0, gamma=0.95)),
                        method=MethodConfig(method='ccrl', omega=5.0))
    params = to_parameters(cfg)

    def value(name: str):
        head, _, leaf = name.partition('.')
        return params[head][leaf] if leaf else params[head]

    declared: dict = {}
    for name, default, _meta in config_fields(sections):
        head, _, leaf = name.partition('.')
        have = head in params and (not leaf or leaf in params[head])
        v = value(name) if have else default
        if leaf:
            declared.setdefault(head, {})[leaf] = v
        else:
            declared[head] = v
    got = from_parameters(declared)
    assert len(got.advisor_list) == 2
    if node != 'supervisor':
        assert got.advisor_list == cfg.advisor_list
