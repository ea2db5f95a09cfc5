"""A node started by ``ccrl launch`` stops when the launcher is gone (no rclpy here).

The launcher starts every node in a process session of its own (so that Ctrl-C in a terminal
reaches only the launcher, which then stops the nodes in order). If the launcher itself dies
without that (SIGKILL, the OOM killer), the nodes would run on as orphans: the simulator and
advisors for ever, the recorder with its bag open. So the launcher puts its pid in
``CCRL_PARENT_PID``, and each node that finds it there checks, twice a second, that it is
still its parent; when it is not, the node stops as on SIGINT (the learner has its checkpoint,
the recorder drains and closes the bag). A node started any other way (no variable) never
stops for this.
"""
from __future__ import annotations

import os
import time
from typing import Mapping

PARENT_VARIABLE = 'CCRL_PARENT_PID'
CHECK_PERIOD = 0.5
"""Seconds between two looks at the parent."""


class ParentWatch:
    """``gone()`` is True once the process named by CCRL_PARENT_PID is no longer our parent."""

    def __init__(self, env: Mapping[str, str] = os.environ) -> None:
        text = env.get(PARENT_VARIABLE, '').strip()
        self.pid = int(text) if text.isdigit() else 0
        self.next_check = 0.0

    def gone(self) -> bool:
        if not self.pid:
            return False
        now = time.monotonic()
        if now < self.next_check:
            return False
        self.next_check = now + CHECK_PERIOD
        return os.getppid() != self.pid
