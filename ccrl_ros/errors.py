"""The one small error hierarchy of ccrl_ros.

Every failure at a boundary (a file, a parameter, a message, a bag) is translated into one of
these, with a one-line message that names the field and the allowed range, so the command line
and the nodes can print it without a traceback.
"""


class CcrlError(Exception):
    """Base of every error ccrl_ros raises on purpose."""


class ConfigError(CcrlError, ValueError):
    """A configuration value (YAML file, node parameter, sweep grid) is missing or out of range."""

    def __init__(self, field: str, message: str, source: str = '') -> None:
        self.field = field
        self.source = source
        where = f'{source}: ' if source else ''
        super().__init__(f'{where}{field}: {message}')


class WorldError(ConfigError):
    """A world file is malformed or describes an impossible world."""


class AdviceError(CcrlError, ValueError):
    """An advice request or reply is invalid (unknown move, NaN, wrong requester)."""


class BagError(CcrlError):
    """A recorded bag cannot be read: not a bag, truncated, wrong topics, unsupported version."""


class ProtocolError(CcrlError):
    """A peer in the ROS system broke the lockstep protocol or did not answer in time."""
