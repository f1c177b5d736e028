"""How an mm_arm process ends once a signal asked it to: in bounded time, with its exit code.

Two guards, both armed by ``node_runtime.run_nodes``:

* ``ShutdownGuard``: the process still runs ``grace`` s after a signal asked it to stop.
* ``ExitDeadline``: the teardown after the spin (executor, nodes, rcl) has not returned.

rclpy calls into rcl and the middleware without releasing the GIL. A teardown call that does
not return then stops every Python thread with it, ``ShutdownGuard``'s too. Seen three times:
a planner process on a loaded machine; a restarted controller in a graph whose controller had
been SIGKILLed (a CPU hog beside it); a plant stuck in ``destroy_node`` (``rcl_node_fini``) in
such a graph (CI, no hog). Which middleware call did not return is not known. ``ExitDeadline``
needs no GIL: faulthandler's watchdog (a C thread) prints the stacks, and a POSIX timer ends
the process with the code it was going to exit with.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import faulthandler
import functools
import os
import sys
import threading
import time
from typing import Any

EXIT_OK = 0

SHUTDOWN_GRACE = 6.0  # s after the context is down (mm_arm up sends SIGKILL at 10 s)
RECORDER_SHUTDOWN_GRACE = 25.0  # s: a recorder writes its last chunk and index first (30 s)
TEARDOWN_DEADLINE = 4.0  # s for a node's teardown (it takes < 2 s; beyond 4 s it is stuck)
RECORDER_TEARDOWN_DEADLINE = 28.0  # s: the last chunk and the index are written in it


class _SigVal(ctypes.Union):
    _fields_ = (("sival_int", ctypes.c_int), ("sival_ptr", ctypes.c_void_p))


class _SigEvent(ctypes.Structure):  # Linux's struct sigevent, SIGEV_THREAD members (64 bytes)
    _fields_ = (
        ("sigev_value", _SigVal),
        ("sigev_signo", ctypes.c_int),
        ("sigev_notify", ctypes.c_int),
        ("sigev_notify_function", ctypes.c_void_p),
        ("sigev_notify_attributes", ctypes.c_void_p),
        ("_pad", ctypes.c_int * 8),
    )


class _TimeSpec(ctypes.Structure):
    _fields_ = (("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long))


class _ITimerSpec(ctypes.Structure):
    _fields_ = (("it_interval", _TimeSpec), ("it_value", _TimeSpec))


_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


@functools.cache
def _libc_with_timers() -> Any | None:
    """libc (glibc >= 2.34 has the timer calls) or librt; None where there are none (macOS)."""
    for name in (None, ctypes.util.find_library("rt")):
        try:
            lib = ctypes.CDLL(name, use_errno=True)
            lib.timer_create, lib.timer_settime, lib.timer_delete, lib._exit  # noqa: B018
            return lib
        except (OSError, AttributeError):
            continue
    return None


def _exit_timer(libc: Any, seconds: float, code: int) -> ctypes.c_void_p | None:
    """A started POSIX timer that calls ``_exit(code)`` in ``seconds``; None if none could be
    made."""
    event = _SigEvent()
    event.sigev_notify = _SIGEV_THREAD
    event.sigev_value.sival_ptr = code  # (the whole register: _exit reads its low int)
    event.sigev_notify_function = ctypes.cast(libc._exit, ctypes.c_void_p).value
    timer = ctypes.c_void_p()
    if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)):
        return None
    whole = int(seconds)
    due = _ITimerSpec(_TimeSpec(0, 0), _TimeSpec(whole, int((seconds - whole) * 1e9)))
    libc.timer_settime(timer, 0, ctypes.byref(due), None)
    return timer


class ExitDeadline:
    """Ends the process with ``code`` ``seconds`` from now, printing every thread's stack just
    before, unless ``cancel()``\\ ed first; a C call holding the GIL does not stop it.

    The exit is a POSIX timer (``timer_create`` with ``SIGEV_THREAD``) whose notify function
    is libc's ``_exit`` itself and whose value is ``code``: glibc calls ``_exit(code)`` on a
    thread of its own, which runs no Python (``sigval`` is one register-sized argument, as
    ``_exit``'s int is on x86-64 and arm64). The stacks come from faulthandler's watchdog
    ``STACKS_AHEAD`` s earlier (a ``Timeout (0:00:03.500000)!`` line for a 4 s deadline, then
    the stacks). Without the timer calls, faulthandler's own exit (code 1) ends the process
    instead.
    """

    STACKS_AHEAD = 0.5  # s

    def __init__(self, seconds: float, code: int) -> None:
        self.seconds, self.code = seconds, code
        self._libc = _libc_with_timers()
        self._timer = _exit_timer(self._libc, seconds, code) if self._libc else None
        if self._timer is None:
            faulthandler.dump_traceback_later(seconds, exit=True)
        else:
            faulthandler.dump_traceback_later(max(seconds - self.STACKS_AHEAD, 1e-3), exit=False)

    def cancel(self) -> None:
        faulthandler.cancel_dump_traceback_later()
        if self._timer is not None:
            self._libc.timer_delete(self._timer)
            self._timer = None


class ShutdownGuard:
    """Ends the process if it is still running ``grace`` s after a stop was asked for
    (``stop`` set: a signal, ``node_runtime.STOP``) or rclpy's context shut down.

    A node must stop on SIGINT/SIGTERM: the signal sets ``stop``, the spin returns and the
    teardown follows. A daemon thread watches both; once either says stop, and the process
    still runs ``grace`` s later, the thread prints every thread's stack (to find the cause)
    and exits with ``EXIT_OK``: the signal asked for the stop. The teardown after the spin has
    its own ``ExitDeadline`` (shorter): this thread cannot run while a stuck C call holds the
    GIL.
    """

    def __init__(self, context: Any, grace: float, stop: threading.Event | None = None) -> None:
        self.context, self.grace = context, grace
        self.stop = stop if stop is not None else threading.Event()
        threading.Thread(target=self._watch, name="mm_arm_shutdown_guard", daemon=True).start()

    def _watch(self) -> None:
        while self.context.ok() and not self.stop.wait(0.2):
            pass
        time.sleep(self.grace)
        ExitDeadline(3.0, EXIT_OK)  # (should printing the stacks itself get stuck)
        print(
            f"[mm_arm] still shutting down {self.grace:g} s after the stop: exiting now "
            "(the stacks below show where it was)",
            file=sys.stderr,
            flush=True,
        )
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        os._exit(EXIT_OK)
