"""Real-time scheduling of a node's process: SCHED_FIFO priority, CPU affinity, memory lock.

What ros2_control does for its 1 kHz loop (``thread_priority`` 50, ``cpu_affinity``,
``lock_memory``), as read-only parameters of the nodes that run the loop (the plant and both
controllers; the planner and the recorder stay normal):

    thread_priority   SCHED_FIFO priority of the thread that runs the 1 kHz work, 1..99; 0 = off
    cpu_affinity      the cores the process's threads may run on; empty = no change
    lock_memory       mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT): a page the loop has
                      touched stays in RAM (no major fault in the loop)
    priority_threads  which threads get the priority (below)

``priority_threads``:

    executor     the thread that spins the node (every callback runs there) and the threads it
                 starts from then on: the EventsExecutor's timer thread, started at the first
                 spin, inherits the policy (Linux threads inherit it from their creator)
    middleware   those and Fast DDS's user-data receive threads (``dds.shm.<port>``,
                 ``dds.udp.<port>`` of the domain's user-data ports: they take the samples
                 off shared memory / the socket and wake the executor). Not the discovery
                 (metatraffic) ones: at the loop's priority, matching a participant that
                 joined (a ``ros2 topic echo``) stalled both controllers 0.1-0.3 s (a
                 watchdog trip, a supervisor stop)
    layered      those at N and every other thread of the process (discovery, events,
                 asynchronous writers, rclpy's) at FIFO 1: below the loop, above every normal
                 task, so a lock one of them holds (a writer's, the participant's: Fast DDS's
                 mutexes do not inherit priority) is released without waiting for the
                 machine's other load
    process      every thread of the process, what ``chrt -f N cmd`` does (the middleware's
                 event, discovery and asynchronous-writer threads too)

They are applied once, by ``node_runtime.run_nodes`` just before the spin (after every node
of the process is built: threads the nodes start on their own -- a recorder's bag writer --
stay normal), from the main thread, which is the executor's. Several nodes in one process
(``mm_stack``) share it: the highest priority, the union of the cores, a lock if any asks.
MCL_ONFAULT (Linux >= 4.4; without it where the kernel refuses it): pages are locked as they
are touched, not all at once when mapped. Without it every later mapping is populated when it
is made, under the process's memory lock: a 64 MB anonymous map took 200 ms here, ten thread
starts (8 MB stacks) 50 ms instead of 12; at the graph's start, when Fast DDS maps the shared
memory of the peers it has just matched, the plant overran 25-125 ms with a watchdog trip in 3
of 4 runs with that lock (docs/benchmarks.md#real-time-settings).

What the kernel refuses (no CAP_SYS_NICE and RLIMIT_RTPRIO below the priority, a container,
a core the machine does not have, RLIMIT_MEMLOCK) is named in one warning and the process
runs on with what was granted.
"""

from __future__ import annotations

import ctypes
import dataclasses
import errno
import os
import re
from collections.abc import Iterable, Sequence
from typing import Any

from mm_msgs_py.validation import ParameterError

PRIORITY_MAX = 99  # SCHED_FIFO's range on Linux is 1..99
PRIORITY_THREADS = ("executor", "middleware", "layered", "process")
BACKGROUND_PRIORITY = 1  # "layered": every other thread of the process
# Fast DDS's receive threads, by name: dds.shm.<port>, dds.udp.<port> (not dds.shm.wdog)
MIDDLEWARE_THREADS = re.compile(r"dds\.(shm|udp)\.(\d+)")
# RTPS well-known ports: 7400 + 250 domain + offset; user data at odd offsets (1 multicast,
# 11 + 2 participant unicast), discovery (metatraffic) at even ones (0, 10 + 2 participant)
PORT_BASE, DOMAIN_GAIN = 7400, 250
MCL_CURRENT, MCL_FUTURE, MCL_ONFAULT = 1, 2, 4
PARAMETERS = ("thread_priority", "cpu_affinity", "lock_memory", "priority_threads")


@dataclasses.dataclass(frozen=True)
class RealtimeSettings:
    """A process's real-time settings (all off by default).

    thread_priority: SCHED_FIFO priority, 0 (off) or 1..99.
    cpu_affinity: core numbers (>= 0) the process may run on; () = no change.
    lock_memory: lock all present and future pages in RAM.
    priority_threads: executor | middleware | layered | process (module docstring)."""

    thread_priority: int = 0
    cpu_affinity: tuple[int, ...] = ()
    lock_memory: bool = False
    priority_threads: str = "executor"

    def __post_init__(self) -> None:
        p = self.thread_priority
        if isinstance(p, bool) or not isinstance(p, int) or not 0 <= p <= PRIORITY_MAX:
            raise ParameterError(
                f"thread_priority = {p!r} is not a whole number in [0, {PRIORITY_MAX}] "
                "(SCHED_FIFO priority; 0 = off)"
            )
        cores = self.cpu_affinity
        if any(isinstance(c, bool) or not isinstance(c, int) or c < 0 for c in cores):
            raise ParameterError(f"cpu_affinity = {list(cores)!r}: core numbers are ints >= 0")
        if not isinstance(self.lock_memory, bool):
            raise ParameterError(f"lock_memory = {self.lock_memory!r} is not true or false")
        if self.priority_threads not in PRIORITY_THREADS:
            raise ParameterError(
                f"priority_threads = {self.priority_threads!r} is not one of "
                + " | ".join(PRIORITY_THREADS)
            )

    @property
    def active(self) -> bool:
        return bool(self.thread_priority or self.cpu_affinity or self.lock_memory)


OFF = RealtimeSettings()

DESCRIPTIONS = {
    "thread_priority": "SCHED_FIFO priority of the thread running the 1 kHz work, 1..99; 0: off "
    "(applied at start; refused without CAP_SYS_NICE / RLIMIT_RTPRIO: warned, runs on)",
    "cpu_affinity": "cores this process may run on, e.g. [1]; empty: no change",
    "lock_memory": "mlockall the process's memory at start (no page faults in the loop)",
    "priority_threads": "which threads get thread_priority: executor (the spinning thread and "
    "its timer thread) | middleware (also Fast DDS's user-data receive threads) | layered "
    "(those, and every other thread at FIFO 1) | process (all, as chrt)",
}


def declare_realtime(node: Any, defaults: RealtimeSettings = OFF) -> RealtimeSettings:
    """Declare the four read-only parameters on ``node`` (before its ``finish_parameters``),
    read and check them; the node keeps them as ``node.realtime_settings`` for ``run_nodes``."""
    from rclpy.parameter import Parameter

    from mm_msgs_py.parameters import declare

    priority = declare(
        node,
        "thread_priority",
        defaults.thread_priority,
        DESCRIPTIONS["thread_priority"],
        low=0,
        high=PRIORITY_MAX,
    )
    # (an empty list has no type for rclpy: the type is given, the value may stay unset)
    cores = declare(
        node,
        "cpu_affinity",
        list(defaults.cpu_affinity) if defaults.cpu_affinity else Parameter.Type.INTEGER_ARRAY,
        DESCRIPTIONS["cpu_affinity"],
        dynamic_typing=False,
    )
    lock = declare(node, "lock_memory", defaults.lock_memory, DESCRIPTIONS["lock_memory"])
    which = declare(
        node, "priority_threads", defaults.priority_threads, DESCRIPTIONS["priority_threads"]
    )
    settings = RealtimeSettings(int(priority), tuple(cores or ()), lock, str(which))
    node.realtime_settings = settings
    return settings


def combined(settings: Iterable[RealtimeSettings]) -> RealtimeSettings:
    """One process's settings from its nodes': the highest priority (and its threads), the
    union of the cores, a memory lock if any asks."""
    items = [s for s in settings if s.active]
    if not items:
        return OFF
    top = max(items, key=lambda s: s.thread_priority)
    cores = tuple(sorted({c for s in items for c in s.cpu_affinity}))
    lock = any(s.lock_memory for s in items)
    return RealtimeSettings(top.thread_priority, cores, lock, top.priority_threads)


def thread_names() -> dict[int, str]:
    """tid -> name of this process's threads (Linux /proc)."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                out[int(tid)] = f.read().strip()
        except OSError:  # (a thread that just ended)
            continue
    return out


def is_user_data_receiver(name: str, domain: int) -> bool:
    """Whether thread ``name`` is a Fast DDS receive thread of a user-data port of ``domain``
    (not discovery's)."""
    match = MIDDLEWARE_THREADS.fullmatch(name)
    if match is None:
        return False
    offset = int(match.group(2)) - PORT_BASE - DOMAIN_GAIN * domain
    return offset > 0 and offset % 2 == 1


def ros_domain() -> int:
    try:
        return int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    except ValueError:
        return 0


def priority_targets(
    which: str, main_tid: int, names: dict[int, str], domain: int = 0
) -> list[int]:
    """The thread ids ``priority_threads`` = ``which`` names (the main thread first)."""
    if which == "process":
        return [main_tid, *(t for t in names if t != main_tid)]
    if which in ("middleware", "layered"):
        dds = [t for t, n in names.items() if is_user_data_receiver(n, domain) and t != main_tid]
        return [main_tid, *dds]
    return [main_tid]


def apply_realtime(settings: RealtimeSettings) -> tuple[list[str], list[str]]:
    """Apply ``settings`` to this process from its main thread: (what was applied, what was
    refused, each with the reason). Never raises for what the kernel refuses."""
    applied: list[str] = []
    refused: list[str] = []
    if not settings.active:
        return applied, refused
    names = thread_names()
    main_tid = threading_native_id()
    if settings.cpu_affinity:  # every thread: the loop's and the ones that would take its core
        have = os.cpu_count() or 1
        cores = {c for c in settings.cpu_affinity if c < have}
        missing = sorted(set(settings.cpu_affinity) - cores)
        if missing:  # (the kernel would take a mask with them, silently)
            refused.append(f"cpu_affinity {missing} (this machine has cores 0..{have - 1})")
        errors = _each_thread(names, lambda tid: os.sched_setaffinity(tid, cores)) if cores else []
        if errors:
            refused.append(f"cpu_affinity {sorted(cores)} ({errors[0]})")
        elif cores:
            applied.append(f"cpu_affinity {sorted(cores)}")
    if settings.lock_memory:
        libc = ctypes.CDLL(None, use_errno=True)
        failed = libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) != 0
        if failed and ctypes.get_errno() == errno.EINVAL:  # (a kernel before 4.4)
            failed = libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0
        if failed:
            err = ctypes.get_errno()
            refused.append(f"lock_memory ({os.strerror(err)}; see RLIMIT_MEMLOCK)")
        else:
            applied.append("lock_memory")
    if settings.thread_priority:
        prio = settings.thread_priority
        targets = priority_targets(settings.priority_threads, main_tid, names, ros_domain())
        param = os.sched_param(prio)
        errors = _each_thread(
            {t: names.get(t, "") for t in targets},
            lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, param),
        )
        rest: dict[int, str] = {}
        if settings.priority_threads == "layered":  # the others first: none runs above N
            rest = {t: n for t, n in names.items() if t not in targets}
            low = os.sched_param(min(BACKGROUND_PRIORITY, prio))
            errors = _each_thread(rest, lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, low))
            if errors:
                refused.append(f"FIFO {low.sched_priority} for the other threads ({errors[0]})")
        what = f"thread_priority {prio} (SCHED_FIFO, {settings.priority_threads} threads"
        if errors:
            refused.append(f"{what}: {errors[0]})")
        else:
            others = f", the other {len(rest)} at FIFO {BACKGROUND_PRIORITY}" if rest else ""
            applied.append(f"{what}: {len(targets)}{others})")
    return applied, refused


def threading_native_id() -> int:
    import threading

    return threading.get_native_id()


def _each_thread(names: dict[int, str], action: Any) -> list[str]:
    """Run ``action(tid)`` for each thread; the errors (the first one's reason first)."""
    errors = []
    for tid in names:
        try:
            action(tid)
        except ProcessLookupError:  # (the thread ended in between)
            continue
        except OSError as err:
            errors.append(f"{err.strerror}")
    return errors


def report(settings: RealtimeSettings, logger: Any) -> tuple[list[str], list[str]]:
    """``apply_realtime`` and log it: one info line for what was applied, one warning naming
    what was refused (the process runs on without it)."""
    applied, refused = apply_realtime(settings)
    if applied:
        logger.info("real time: " + ", ".join(applied))
    if refused:
        logger.warning(
            "real time refused: " + "; ".join(refused) + " -- running on without it "
            "(needs CAP_SYS_NICE or RLIMIT_RTPRIO, cores that exist, RLIMIT_MEMLOCK)"
        )
    return applied, refused


def scheduling_of(tid: int) -> tuple[int, int]:
    """(policy, priority) of thread ``tid`` (os.SCHED_FIFO, ...)."""
    return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority


__all__: Sequence[str] = (
    "OFF",
    "PARAMETERS",
    "PRIORITY_THREADS",
    "RealtimeSettings",
    "apply_realtime",
    "combined",
    "declare_realtime",
    "report",
)
