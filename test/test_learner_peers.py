"""The learner's settings check lists its peers from the graph (nodes/learner_peers.py), on a
stand-in node: no ROS process."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

pytest.importorskip('rclpy')

from ccrl_ros import protocol
from ccrl_ros.nodes.learner_peers import UNKNOWN_NODE_NAME, SettingsCheck


class GraphNode:
    """What SettingsCheck.peers reads of a node: its name and the publishers of a topic."""

    def __init__(self, publishers: dict[str, list[tuple[str, str]]]) -> None:
        self.publishers = publishers

    def get_fully_qualified_name(self) -> str:
        return '/learner'

    def resolve_topic_name(self, topic: str) -> str:
        return '/' + topic

    def get_publishers_info_by_topic(self, topic: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_namespace=ns, node_name=name)
                for ns, name in self.publishers.get(topic, [])]


def peers(publishers: dict[str, list[tuple[str, str]]]) -> tuple[list[str], bool]:
    return SettingsCheck(GraphNode(publishers), False, {}).peers()


OBS, MODE = '/' + protocol.OBSERVATION, '/' + protocol.MODE


def test_every_kind_of_peer_named_completes_the_list() -> None:
    assert peers({OBS: [('/', 'simulator')], MODE: [('/', 'supervisor')]}) == (
        ['/simulator', '/supervisor'], True)
    assert peers({OBS: [('/', 'simulator')]}) == (['/simulator'], False)


def test_an_endpoint_whose_node_the_graph_does_not_know_yet_is_waited_for() -> None:
    """The graph lists a publisher before its node's information arrives, under rmw's
    placeholder name: the list is not complete, and the placeholder is no peer (under load the
    check once asked it for its parameters for 10 s and left the supervisor unchecked)."""
    unknown = ('_NODE_NAMESPACE_UNKNOWN_', UNKNOWN_NODE_NAME)
    assert peers({OBS: [('/', 'simulator')], MODE: [unknown]}) == (['/simulator'], False)
    assert peers({OBS: [('/', 'simulator'), unknown], MODE: [('/', 'supervisor')]}) == (
        ['/simulator', '/supervisor'], False)
