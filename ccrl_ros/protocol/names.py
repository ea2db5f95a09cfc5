"""Every topic and service name of a session, with its message type, and the topic lists."""
from __future__ import annotations

from ccrl_ros.config import MAX_ADVISORS
from ccrl_ros.core.world import N_ACTIONS

N_MOVES = N_ACTIONS


# --- names: relative to the session's namespace unless they start with / ----------------

ACTION = 'action'
OBSERVATION = 'observation'
MODE = 'mode'
MODE_CURRENT = 'mode/current'
EPISODE_SUMMARY = 'episode_summary'
SESSION_CONFIG = 'session_config'
SESSION_STATUS = 'session_status'
WORLD = 'world'
WORLD_MARKERS = 'world_markers'
ROBOT_MARKER = 'robot_marker'
DIAGNOSTICS = '/diagnostics'
ROSOUT = '/rosout'
REQUEST_ADVICE = 'request_advice'
SERVICE_EVENTS = '_service_event'
"""The last part of a service's introspection topic (``<service>/_service_event``)."""
SELF_TEST = 'self_test'
RECORDER_STATUS = 'recorder/status'
START = '~/start'
"""The learner's start service (private name); from outside: :data:`LEARNER_START`."""
LEARNER_START = 'learner/start'
ADVICE_PROMPT = 'advice_prompt'
ADVICE_PROMPT_MARKER = 'advice_prompt_marker'
CMD_VEL = 'cmd_vel'
FRAME = 'grid'
"""The frame of every marker: one cell = 1 m, cell (x, y, z) the unit cube at its corner."""

STRING = 'std_msgs/msg/String'
STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'
STATUS_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
INT_ARRAY = 'std_msgs/msg/Int32MultiArray'
FLOAT_ARRAY = 'std_msgs/msg/Float64MultiArray'
ADVICE_EVENT = 'rcl_interfaces/srv/SetParameters_Event'
LOG = 'rcl_interfaces/msg/Log'

TYPES = {ACTION: INT_ARRAY, OBSERVATION: FLOAT_ARRAY, MODE: STATUS, MODE_CURRENT: STATUS,
         EPISODE_SUMMARY: STATUS, SESSION_CONFIG: STRING, SESSION_STATUS: STATUS,
         WORLD: STRING, WORLD_MARKERS: 'visualization_msgs/msg/MarkerArray',
         ROBOT_MARKER: 'visualization_msgs/msg/Marker', DIAGNOSTICS: STATUS_ARRAY,
         ROSOUT: LOG}
"""Topic -> message type of every topic a session publishes (besides the advice events)."""

ROBOT_TOPICS = (ACTION, OBSERVATION, MODE, EPISODE_SUMMARY, SESSION_CONFIG, WORLD,
                WORLD_MARKERS, ROBOT_MARKER)
"""One robot's topics that ``ccrl launch`` records (a fleet: the robot's own recorder) and
waits for the recorder to have matched before the session starts."""
SESSION_TOPICS = (ACTION, OBSERVATION, MODE, MODE_CURRENT, EPISODE_SUMMARY, SESSION_CONFIG,
                  SESSION_STATUS, WORLD, WORLD_MARKERS, ROBOT_MARKER)
"""Every topic of one session (the recorder closes once nobody publishes on them)."""
LEARNER_RECORDED = ROBOT_TOPICS[:5] + (SESSION_STATUS,) + ROBOT_TOPICS[5:] + (DIAGNOSTICS,)
"""What a learner with ``record`` waits for the recorder to have matched (besides the advice
events): the robot's topics, its session_status and /diagnostics."""
LAUNCH_RECORDED = ROBOT_TOPICS + (DIAGNOSTICS,)
"""What ``ccrl launch`` waits for one robot's recorder to have matched (besides the events)."""
ANALYSED = (SESSION_CONFIG, WORLD, MODE, EPISODE_SUMMARY, ACTION, OBSERVATION)
"""The topics every bag the analysis reads must hold."""
REQUIRED = {t: TYPES[t] for t in ANALYSED}


def advice_service(index: int, n_advisors: int) -> str:
    """The (relative) name of advisor ``index``'s service: ``request_advice`` when the session
    has one advisor, ``advisor_<index>/request_advice`` when it has several."""
    return REQUEST_ADVICE if n_advisors == 1 else f'advisor_{index}/{REQUEST_ADVICE}'


def events_topic(service: str) -> str:
    """The introspection topic of ``service``."""
    return f'{service}/{SERVICE_EVENTS}'


ADVICE_EVENTS = tuple([events_topic(REQUEST_ADVICE)] + [
    events_topic(advice_service(i, MAX_ADVISORS)) for i in range(MAX_ADVISORS)])
"""Relative topics of the advice events: one advisor's, then those of advisors 0..3 of a
session with several (advisor index = position - 1)."""
REQUEST_SENT, REQUEST_RECEIVED, RESPONSE_SENT, RESPONSE_RECEIVED = range(4)
"""``info.event_type`` of a service event (service_msgs/msg/ServiceEventInfo)."""


def event_advisor(topic: str) -> int | None:
    """The advisor index of a relative advice events topic (None: not one)."""
    if topic not in ADVICE_EVENTS:
        return None
    return max(ADVICE_EVENTS.index(topic) - 1, 0)


__all__ = ['N_MOVES', 'ACTION', 'OBSERVATION', 'MODE', 'MODE_CURRENT', 'EPISODE_SUMMARY',
           'SESSION_CONFIG', 'SESSION_STATUS', 'WORLD', 'WORLD_MARKERS', 'ROBOT_MARKER',
           'DIAGNOSTICS', 'ROSOUT', 'REQUEST_ADVICE', 'SERVICE_EVENTS', 'SELF_TEST',
           'RECORDER_STATUS', 'START', 'LEARNER_START', 'ADVICE_PROMPT', 'ADVICE_PROMPT_MARKER',
           'CMD_VEL', 'FRAME', 'STRING', 'STATUS', 'STATUS_ARRAY', 'INT_ARRAY', 'FLOAT_ARRAY',
           'ADVICE_EVENT', 'LOG', 'TYPES', 'ROBOT_TOPICS', 'SESSION_TOPICS', 'LEARNER_RECORDED',
           'LAUNCH_RECORDED', 'ANALYSED', 'REQUIRED', 'advice_service', 'events_topic',
           'ADVICE_EVENTS', 'REQUEST_SENT', 'REQUEST_RECEIVED', 'RESPONSE_SENT',
           'RESPONSE_RECEIVED', 'event_advisor']
