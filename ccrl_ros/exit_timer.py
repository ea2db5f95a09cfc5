"""A process exit at a deadline that needs no Python: a POSIX timer whose expiry calls libc's
``_exit(code)`` on a thread of libc's own (``timer_create`` with ``SIGEV_THREAD``).

Why: a node's teardown guard (nodes/common.py ``guard_teardown``) must end a process whose
rclpy teardown hangs, with the node's own exit code. A Python timer thread cannot do that when
the hang holds the interpreter's lock (seen here: an advisor stuck in rclpy's
``destroy_node``, in C++ that keeps the GIL, its two timer threads waiting for the lock), and
faulthandler's watchdog, which needs no lock, can only exit with code 1. libc's timer thread
runs no Python, so the lock does not matter; its function receives the timer's value, here
the exit code (``union sigval``'s int, passed as ``_exit``'s argument).

Linux (glibc or musl) only; elsewhere, or should libc lack the calls, :func:`arm` returns None
and the caller keeps its other means. No rclpy here.
"""
from __future__ import annotations

import ctypes
import functools
import math
from typing import Callable

SIGEV_THREAD = 2
CLOCK_MONOTONIC = 1


class _SigVal(ctypes.Union):
    _fields_ = [('sival_int', ctypes.c_int), ('sival_ptr', ctypes.c_void_p)]


class _SigEvThread(ctypes.Structure):
    _fields_ = [('function', ctypes.c_void_p), ('attribute', ctypes.c_void_p)]


class _SigEvUnion(ctypes.Union):
    _fields_ = [('pad', ctypes.c_int * 12), ('tid', ctypes.c_int), ('thread', _SigEvThread)]


class _SigEvent(ctypes.Structure):
    """struct sigevent (64 bytes on Linux)."""
    _fields_ = [('value', _SigVal), ('signo', ctypes.c_int), ('notify', ctypes.c_int),
                ('un', _SigEvUnion)]


class _TimeSpec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


class _ITimerSpec(ctypes.Structure):
    _fields_ = [('it_interval', _TimeSpec), ('it_value', _TimeSpec)]


@functools.cache
def _libc() -> ctypes.CDLL | None:
    """libc with the timer calls' signatures, loaded once (a process arms a guard or two)."""
    for name in (None, 'librt.so.1'):  # glibc >= 2.34 has the timers in libc itself
        try:
            lib = ctypes.CDLL(name, use_errno=True)
            lib.timer_create.argtypes = [ctypes.c_int, ctypes.POINTER(_SigEvent),
                                         ctypes.POINTER(ctypes.c_void_p)]
            lib.timer_settime.argtypes = [ctypes.c_void_p, ctypes.c_int,
                                          ctypes.POINTER(_ITimerSpec), ctypes.c_void_p]
            lib.timer_delete.argtypes = [ctypes.c_void_p]
            getattr(lib, '_exit')  # present, or AttributeError
        except (OSError, AttributeError):
            continue
        return lib
    return None


def arm(code: int, seconds: float) -> Callable[[], None] | None:
    """Exit the process with ``code`` ``seconds`` from now, whatever its threads are doing;
    the function returned cancels it. None where the timer cannot be made."""
    if ctypes.sizeof(_SigEvent) != 64 or not (0 < seconds < 1e6) or math.isnan(seconds):
        return None
    lib = _libc()
    if lib is None:
        return None
    event = _SigEvent()
    event.notify = SIGEV_THREAD
    event.value.sival_int = int(code)
    event.un.thread.function = ctypes.cast(lib._exit, ctypes.c_void_p).value
    timer = ctypes.c_void_p()
    if lib.timer_create(CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        return None
    whole = int(seconds)
    spec = _ITimerSpec(_TimeSpec(0, 0), _TimeSpec(whole, int((seconds - whole) * 1e9)))
    if lib.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
        lib.timer_delete(timer)
        return None
    cancelled: list[bool] = []

    def cancel() -> None:
        if not cancelled:
            cancelled.append(True)
            lib.timer_delete(timer)
    return cancel
