"""What every mm_arm node's ``main`` shares: init, spin, clean exit on SIGINT/SIGTERM.

A node's ``main`` is one line: ``return run_node(PlantNode, args)``. A configuration error
(``ParameterError``) is reported in one line and exits with code 2; SIGINT/SIGTERM end the spin
and exit with 0; any other exception propagates (non-zero exit). A signal only asks for the stop
(``STOP``): the spin loop ends between two callbacks, and the context is shut down after the
executor and the nodes, so no callback ever runs on a context that is going away. (rclpy's own
handler shuts the context down from the signal, while a callback may be running: a real-time
plant's timer then failed to publish, "publisher's context is invalid", 1-2 stops in 10; the
EventsExecutor logs such an exception as FATAL with a traceback.) On the way out a node with
``published_counts()`` prints ``[mm_arm] published {"topic": count, ...}`` (JSON) to stderr,
and the Fast DDS shared-memory files it leaves orphaned are removed (``shm_cleanup``).
"""

from __future__ import annotations

import contextlib
import faulthandler
import gc
import inspect
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from mm_msgs_py.process_exit import (
    EXIT_OK,
    RECORDER_SHUTDOWN_GRACE,
    RECORDER_TEARDOWN_DEADLINE,
    SHUTDOWN_GRACE,
    TEARDOWN_DEADLINE,
    ExitDeadline,
    ShutdownGuard,
)
from mm_msgs_py.validation import ParameterError

EXIT_CONFIG_ERROR = 2
EXIT_RUNTIME_ERROR = 1


PUBLISHED = "[mm_arm] published"  # the line a node prints at exit: its published counts


def published_counts_in(text: str) -> dict[str, int] | None:
    """The counts of the last ``[mm_arm] published {...}`` line in a node's output (None if
    it printed none): what soak tests and tests compare with a recording."""
    lines = [line for line in text.splitlines() if line.startswith(PUBLISHED + " ")]
    return json.loads(lines[-1][len(PUBLISHED) + 1 :]) if lines else None


class LogThrottle:
    """At most one log line per ``period`` seconds (monotonic), decided without rclpy.

        if self._late_log.due():
            self.get_logger().warning("feedback late")

    rclpy's own ``throttle_duration_sec`` identifies its caller (``inspect.getframeinfo``, a
    ``realpath`` and ``stat`` of the source file) on every call, even one it then suppresses:
    about 0.4 ms here, 40 % of a 1 kHz period, paid on every late sample exactly when the
    loop is already behind. ``due()`` costs a clock read; ``suppressed`` counts the lines not
    logged since the last one, so the next one can say how many there were.
    """

    def __init__(self, period: float) -> None:
        self.period = period
        self.suppressed = 0
        self._next = -math.inf

    def due(self) -> bool:
        now = time.monotonic()
        if now < self._next:
            self.suppressed += 1
            return False
        self._next = now + self.period
        return True

    def and_more(self) -> str:
        """`` (and N more)`` for the lines suppressed since the last one ('' if none); resets."""
        n, self.suppressed = self.suppressed, 0
        return f" (and {n} more since the last)" if n else ""


def without_timer_info(callback: Callable[[], Any]) -> Callable[[], None]:
    """``callback`` for ``create_timer`` with its signature declared up front: the
    EventsExecutor calls ``inspect.signature`` on a timer's callback every time it fires (to
    look for a ``TimerInfo`` parameter), 24 us for a bound method, 3 us for this."""

    def fire() -> None:
        callback()

    fire.__signature__ = inspect.Signature()  # type: ignore[attr-defined]
    return fire


class PeerTimeoutError(RuntimeError):
    """A peer the node depends on stopped answering (the message names the topic)."""


_RCLPY_UP = [False]
# Set by SIGINT/SIGTERM once rclpy is up: the spin ends at its next turn (see the docstring).
STOP = threading.Event()


def serve_trigger(node: Any, name: str, action: Callable[[], str]) -> Any:
    """A std_srvs/Trigger service on ``node`` that runs ``action`` and answers success with
    the message it returns."""
    from std_srvs.srv import Trigger

    def answer(request: Any, response: Any) -> Any:
        response.message = action()
        response.success = True
        return response

    return node.create_service(Trigger, name, answer)


def _request_stop(signum: int, frame: Any) -> None:
    """SIGINT/SIGTERM: ask the spin to end (``STOP``); it runs between two bytecodes of the
    main thread, so it only sets a flag. Before rclpy is up, stop as Ctrl-C would."""
    if not _RCLPY_UP[0]:
        raise KeyboardInterrupt
    STOP.set()


def cheapest_executor() -> Any:
    """rclpy's EventsExecutor (~4-6x less overhead per callback than the
    SingleThreadedExecutor: 78 against 514 us for a 3-message tick on the dev machine), or the
    SingleThreadedExecutor where this rclpy has no EventsExecutor."""
    try:
        if os.environ.get("MM_ARM_EXECUTOR") == "single":  # (to compare the two)
            raise ImportError
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    return EventsExecutor()


class ProcessSpinner:
    """The executors of one process's nodes, spun until shutdown or a node is ``finished``.

    Nodes that take their own subscriptions in batches (``polls_subscriptions``: the
    recorder) go on a SingleThreadedExecutor, which leaves their polled callback group out of
    its wait set, so a recorded message costs no executor event; it is spun without blocking
    every ``POLL_SLICE`` for their timers and services. The EventsExecutor would run a
    callback per message (~30 us of executor work each, 6 a period at 1 kHz: a fifth of the
    1 ms period in ``mm_stack``). Every other node is on the cheapest executor, and so are
    they when the process has an intra-process bus: their per-sample topics come by the bus
    then, what is left on the middleware is a few messages a second, and turning a second
    executor between slices of the first (a wait set built each turn, ~0.1-0.5 ms) made the
    plant's 1 ms timer fire up to a period late in ``mm_stack``.
    """

    POLL_SLICE = 0.005  # s wall between turns of the polled nodes' executor
    CHECK_PERIOD = 0.02  # s wall between checks for shutdown and a finished node

    def __init__(self, nodes: Sequence[Any], bus: Any = None) -> None:
        """``bus``: the nodes' ``intra_process.IntraProcess`` (None: they have none); a drain
        it cut short ends the slice, and the spin goes on with it between executor events."""
        from rclpy.executors import SingleThreadedExecutor

        self.nodes = list(nodes)
        self.bus = bus
        polled = [
            n for n in self.nodes if getattr(n, "polls_subscriptions", False) and bus is None
        ]
        others = [n for n in self.nodes if n not in polled]
        self.executor = cheapest_executor() if others else None
        self.polled = SingleThreadedExecutor() if polled else None
        # (the EventsExecutor runs every subscription's callback, a polled group's too)
        events = bool(others) and not isinstance(self.executor, SingleThreadedExecutor)
        for node in others:
            self.executor.add_node(node)
            if events and getattr(node, "polls_subscriptions", False):
                node.messages_by_callback = True  # its polls need not take any more
        for node in polled:
            self.polled.add_node(node)
        self._finishing = [n for n in self.nodes if hasattr(n, "finished")]
        # A slice's future is completed when a node finishes (its finish_callbacks), so the
        # spin stops right after the callback that finished it, as a spin_once loop would.
        # (One future a slice: spin_until_future_complete adds a done-callback on each call.)
        self._slice: Any = None
        for node in self._finishing:
            callbacks = getattr(node, "finish_callbacks", None)
            if callbacks is not None:
                callbacks.append(self._mark_done)
        if bus is not None:
            bus.on_backlog.append(self._mark_done)

    def _mark_done(self) -> None:
        if self._slice is not None and not self._slice.done():
            self._slice.set_result(True)

    def _spin_slice(self, seconds: float) -> None:
        from rclpy.task import Future

        self._slice = Future()
        self.executor.spin_until_future_complete(self._slice, timeout_sec=seconds)

    def _finished(self) -> bool:
        return STOP.is_set() or any(node.finished for node in self._finishing)

    def spin(self) -> None:
        import rclpy

        ok, executor, polled, bus = rclpy.ok, self.executor, self.polled, self.bus
        if executor is None:  # only polled nodes (the recorder alone): its timers wake it
            while ok() and not self._finished():
                polled.spin_once(timeout_sec=0.1)
            return
        # spin_until_future_complete runs events until the timeout (or a node finishing)
        # without returning to Python between them: 18 % less CPU than a spin_once loop in
        # mm_stack at 1 kHz (699 -> 555-577 us a period)
        seconds = self.CHECK_PERIOD if polled is None else self.POLL_SLICE
        next_poll = time.monotonic()
        while ok() and not self._finished():
            if bus is not None and bus.backlog:  # (lockstep: samples for more than BUDGET)
                bus.resume()
                executor.spin_once(timeout_sec=0.0)  # a ready timer or message in between
            else:
                self._spin_slice(seconds)
            if polled is not None and time.monotonic() >= next_poll:
                next_poll = time.monotonic() + self.POLL_SLICE
                polled.spin_once(timeout_sec=0.0)
        if bus is not None and ok() and not STOP.is_set():
            bus.flush()  # a node finished: what its last sample said is heard

    def shutdown(self) -> None:
        for executor in (self.executor, self.polled):
            if executor is not None:
                for node in self.nodes:
                    if node in executor.get_nodes():
                        executor.remove_node(node)
                executor.shutdown()


def _apply_realtime_settings(nodes: Sequence[Any]) -> None:
    """The process's real-time settings (``realtime_settings``), from its nodes' parameters."""
    from mm_msgs_py import realtime_settings as rt

    owners = [n for n in nodes if getattr(n, "realtime_settings", None) is not None]
    settings = rt.combined(n.realtime_settings for n in owners)
    if settings.active:
        rt.report(settings, owners[0].get_logger())


def run_node(node_factory: Callable[[], Any], args: Sequence[str] | None = None) -> int:
    """Init rclpy with ``args`` (None: sys.argv), build the node, spin it to the end."""
    return run_nodes([node_factory], args)


def run_nodes(
    node_factories: Sequence[Callable[[], Any]],
    args: Sequence[str] | None,
    intra_process: bool | None = None,
) -> int:
    """Several nodes in one process on one executor, as a component container holds them:
    each is built in turn (a configuration error in any stops all, exit 2) and they spin
    until a signal, or until one of them is ``finished`` (the plant at its duration).

    ``intra_process`` (None: when there are several nodes): their per-sample topics go
    between them over ``mm_msgs_py.intra_process`` instead of the middleware, and the nodes
    on sim time follow its ``/clock``."""
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from mm_msgs_py import intra_process as bus_module
    from mm_msgs_py.parameters import composed_nodes
    from mm_msgs_py.shm_cleanup import mapped_segments, orphaned_segments_removed

    # Not rclpy's signal handler (it shuts the context down under a running callback), nor
    # Python's default one (KeyboardInterrupt at any bytecode of a callback, between a publish
    # and its count, say): a flag the spin loop reads between callbacks.
    STOP.clear()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _request_stop)
    if hasattr(signal, "SIGUSR1"):  # `kill -USR1 PID`: every thread's stack (a C handler)
        faulthandler.register(signal.SIGUSR1, all_threads=True, chain=False)
    nodes: list[Any] = []
    executor = None
    segments: set = set()
    code = EXIT_OK
    grace, teardown_deadline = SHUTDOWN_GRACE, TEARDOWN_DEADLINE
    try:
        rclpy.init(
            args=list(args) if args is not None else None,
            signal_handler_options=SignalHandlerOptions.NO,
        )
    except Exception as err:  # rcl could not parse the command line: nothing has started
        print(
            f"[mm_arm] cannot start: {type(err).__name__}: {err} (check the --ros-args; a -p "
            "value must be one line of YAML: give lists and mappings in a --params-file)",
            file=sys.stderr,
        )
        return EXIT_CONFIG_ERROR
    try:
        _RCLPY_UP[0] = True
        # (from now on: a stop asked for while the nodes are built is bounded too)
        guard = ShutdownGuard(rclpy.get_default_context(), grace, STOP)
        if intra_process is None:
            intra_process = len(node_factories) > 1
        bus = bus_module.IntraProcess() if intra_process else None
        with composed_nodes(), bus_module.enabled(bus) if bus else contextlib.nullcontext():
            for factory in node_factories:  # (a typo is what no node of the process declares)
                nodes.append(factory())
        if bus is not None:
            for node in nodes:
                bus.follow_clock(node)
        recorder = any(getattr(n, "polls_subscriptions", False) for n in nodes)
        if recorder:
            grace, teardown_deadline = RECORDER_SHUTDOWN_GRACE, RECORDER_TEARDOWN_DEADLINE
        guard.grace = grace
        # What exists now lives as long as the nodes: keep it out of the collector's way (full
        # collections of 0.1-0.2 s were seen otherwise, longer than the real-time watchdog).
        gc.collect()
        gc.freeze()
        executor = ProcessSpinner(nodes, bus)
        _apply_realtime_settings(nodes)  # (this thread spins: its timer thread inherits)
        executor.spin()
    except (ParameterError, ParameterException) as err:  # (rclpy's: a value of another type)
        print(f"[mm_arm] configuration error: {err}", file=sys.stderr)
        code = EXIT_CONFIG_ERROR
    except PeerTimeoutError as err:
        print(f"[mm_arm] {err}", file=sys.stderr)
        code = EXIT_RUNTIME_ERROR
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_OK
    except Exception:
        # The context shut down by someone else while a callback ran (an external
        # rclpy.shutdown): what that callback raises then is part of shutting down.
        if rclpy.ok():
            code = EXIT_RUNTIME_ERROR  # (what the traceback's exit will be)
            raise
        code = EXIT_OK
    finally:
        # A teardown stuck in a middleware call holds the GIL: the process still ends, with
        # this code and the stacks printed (cancelled once the teardown is done).
        deadline = ExitDeadline(teardown_deadline, code)
        segments = mapped_segments()  # before shutdown unmaps them
        counts: dict[str, int] = {}
        for node in nodes:
            published = getattr(node, "published_counts", None)
            if callable(published):  # for soak tests: what was sent, to compare with a bag
                counts.update(published())
        if any(callable(getattr(node, "published_counts", None)) for node in nodes):
            print(f"{PUBLISHED} {json.dumps(counts)}", file=sys.stderr, flush=True)
        if executor is not None:  # (the EventsExecutor holds the nodes' handles till then)
            executor.shutdown()
            executor = None
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        orphaned_segments_removed(segments)
        deadline.cancel()
    return code
