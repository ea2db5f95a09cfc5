"""The one small error hierarchy of ccrl_ros.

Every failure at a boundary (a file, a parameter, a message, a bag) is translated into one of
these, with a one-line message that names the field and the allowed range, so the command line
and the nodes can print it without a traceback. The text of every error is one line of at most
:data:`MAX_MESSAGE` characters (:func:`one_line`), whatever value it quotes: a value is quoted
with :func:`short_repr`, and the message is cut where it would grow past that length.
"""
from __future__ import annotations

import errno
import os
import re
import reprlib
from contextlib import contextmanager
from typing import Any, Iterator

MAX_MESSAGE = 400
"""Most characters of an error's text (the rest is cut, and its length said)."""

_LINE_BREAKS = re.compile(r'\s*[\n\r\t\v\f\x85\u2028\u2029]\s*')
_CONTROL = re.compile(r'[\x00-\x1f\x7f-\x9f]')

_REPR = reprlib.Repr()
_REPR.maxlevel = 2
_REPR.maxlist = _REPR.maxtuple = _REPR.maxset = _REPR.maxdict = 5
_REPR.maxstring = 80
_REPR.maxother = 80
_REPR.maxlong = 40


def short_repr(value: Any) -> str:
    """``repr(value)`` bounded in length and nesting (a value quoted in an error message)."""
    return _REPR.repr(value)


def one_line(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` on one line (line breaks become spaces, other control characters escapes),
    cut to ``limit`` characters."""
    if len(text) > 4 * limit:  # cut first: never scan a huge text
        text = text[:4 * limit]
    text = _LINE_BREAKS.sub(' ', text)
    text = _CONTROL.sub(lambda m: f'\\x{ord(m.group()):02x}', text).strip()
    if len(text) > limit:
        text = text[:limit - 20].rstrip() + ' ... (cut)'
    return text


class CcrlError(Exception):
    """Base of every error ccrl_ros raises on purpose; its text is always one short line."""

    def __str__(self) -> str:
        return one_line(super().__str__())


class ConfigError(CcrlError, ValueError):
    """A configuration value (YAML file, node parameter, sweep grid) is missing or out of range."""

    def __init__(self, field: str, message: str, source: str = '') -> None:
        self.field = field
        self.source = source
        self.reason = message
        """The message without the source and the field."""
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


class OutputError(CcrlError):
    """A result file cannot be written (the disk full, a file size limit, no permission): the
    message names the file; the writer has removed its partial files and kept what was
    finished."""

    def __init__(self, path: str, err: OSError, hint: str = '') -> None:
        self.path = path
        reason = err.strerror or str(err).split('\n')[0] or type(err).__name__
        if err.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
            reason += ' (the disk is full or a file size limit is set)'
        super().__init__(f'cannot write {path}: {reason}' + (f'; {hint}' if hint else ''))


@contextmanager
def writing(path: str, partial: str | None = None, hint: str = '') -> Iterator[None]:
    """Write ``path`` (through ``partial``, its temporary name, if given): an OSError becomes
    one :class:`OutputError` naming ``path`` (and ``hint``), the partial file removed. Only
    ``partial`` is ever removed, never ``path`` (it may be a good file from before: write
    through a partial and ``os.replace`` to keep it whole)."""
    try:
        yield
    except OSError as err:
        if partial:
            try:
                os.remove(partial)
            except OSError:
                pass
        raise OutputError(path, err, hint) from None
