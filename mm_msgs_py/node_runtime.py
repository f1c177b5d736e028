"""What every mm_arm node's ``main`` shares: init, spin, clean exit on SIGINT/SIGTERM.

A node's ``main`` is one line: ``return run_node(PlantNode, args)``. A configuration error
(``ParameterError``) is reported in one line and exits with code 2; SIGINT/SIGTERM end the spin
and exit with 0 (an exception a callback raises while the signal shuts the context down counts as
part of that); any other exception propagates (non-zero exit). On the way out a node with
``published_counts()`` prints ``[mm_arm] published {"topic": count, ...}`` (JSON) to stderr,
and the Fast DDS shared-memory files it leaves orphaned are removed (``shm_cleanup``).
"""

from __future__ import annotations

import gc
import json
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from mm_msgs_py.validation import ParameterError

EXIT_OK = 0
EXIT_CONFIG_ERROR = 2
EXIT_RUNTIME_ERROR = 1


PUBLISHED = "[mm_arm] published"  # the line a node prints at exit: its published counts


def published_counts_in(text: str) -> dict[str, int] | None:
    """The counts of the last ``[mm_arm] published {...}`` line in a node's output (None if
    it printed none): what soak tests and tests compare with a recording."""
    lines = [line for line in text.splitlines() if line.startswith(PUBLISHED + " ")]
    return json.loads(lines[-1][len(PUBLISHED) + 1 :]) if lines else None


class PeerTimeoutError(RuntimeError):
    """A peer the node depends on stopped answering (the message names the topic)."""


_RCLPY_UP = [False]


def serve_trigger(node: Any, name: str, action: Callable[[], str]) -> Any:
    """A std_srvs/Trigger service on ``node`` that runs ``action`` and answers success with
    the message it returns."""
    from std_srvs.srv import Trigger

    def answer(request: Any, response: Any) -> Any:
        response.message = action()
        response.success = True
        return response

    return node.create_service(Trigger, name, answer)


def _let_rclpy_shut_down(signum: int, frame: Any) -> None:
    """The Python-level handler behind rclpy's: nothing to do (rclpy shuts the context down).
    Before rclpy.init has put its handler in front, stop as Ctrl-C would."""
    if not _RCLPY_UP[0]:
        raise KeyboardInterrupt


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


def run_node(node_factory: Callable[[], Any], args: Sequence[str] | None = None) -> int:
    """Init rclpy with ``args`` (None: sys.argv), build the node, spin it to the end."""
    return run_nodes([node_factory], args)


def run_nodes(node_factories: Sequence[Callable[[], Any]], args: Sequence[str] | None) -> int:
    """Several nodes in one process on one executor, as a component container holds them:
    each is built in turn (a configuration error in any stops all, exit 2) and they spin
    until a signal, or until one of them is ``finished`` (the plant at its duration)."""
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    from mm_msgs_py.parameters import composed_nodes
    from mm_msgs_py.shm_cleanup import mapped_segments, orphaned_segments_removed

    # rclpy's signal handler shuts the context down and then calls the handler it replaced;
    # Python's default one would raise KeyboardInterrupt at any bytecode of a running callback
    # (between a publish and its count, say). A no-op there lets the callback finish and the
    # spin loop below end on the shut-down context instead.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _let_rclpy_shut_down)
    nodes: list[Any] = []
    executor = None
    segments: set = set()
    code = EXIT_OK
    try:
        rclpy.init(args=list(args) if args is not None else None)
    except Exception as err:  # rcl could not parse the command line: nothing has started
        print(
            f"[mm_arm] cannot start: {type(err).__name__}: {err} (check the --ros-args; a -p "
            "value must be one line of YAML: give lists and mappings in a --params-file)",
            file=sys.stderr,
        )
        return EXIT_CONFIG_ERROR
    try:
        _RCLPY_UP[0] = True
        with composed_nodes():  # (a typo is what no node of the process declares)
            for factory in node_factories:
                nodes.append(factory())
        # What exists now lives as long as the nodes: keep it out of the collector's way (full
        # collections of 0.1-0.2 s were seen otherwise, longer than the real-time watchdog).
        gc.collect()
        gc.freeze()
        executor = cheapest_executor()
        for node in nodes:
            executor.add_node(node)
        while rclpy.ok() and not any(getattr(node, "finished", False) for node in nodes):
            executor.spin_once(timeout_sec=0.1)
    except (ParameterError, ParameterException) as err:  # (rclpy's: a value of another type)
        print(f"[mm_arm] configuration error: {err}", file=sys.stderr)
        code = EXIT_CONFIG_ERROR
    except PeerTimeoutError as err:
        print(f"[mm_arm] {err}", file=sys.stderr)
        code = EXIT_RUNTIME_ERROR
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_OK
    except Exception:
        # A signal shuts the context down while a callback may still be running (a timer
        # querying the graph, say): what that callback raises then is part of shutting down.
        if rclpy.ok():
            raise
        code = EXIT_OK
    finally:
        segments = mapped_segments()  # before shutdown unmaps them
        counts: dict[str, int] = {}
        for node in nodes:
            published = getattr(node, "published_counts", None)
            if callable(published):  # for soak tests: what was sent, to compare with a bag
                counts.update(published())
        if any(callable(getattr(node, "published_counts", None)) for node in nodes):
            print(f"{PUBLISHED} {json.dumps(counts)}", file=sys.stderr, flush=True)
        for node in nodes:
            if executor is not None:  # (the EventsExecutor holds the nodes' handles till then)
                executor.remove_node(node)
        if executor is not None:
            executor.shutdown()
            executor = None
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        orphaned_segments_removed(segments)
    return code
