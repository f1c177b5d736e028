"""Lockstep stepping of the plant node: the plant owns time and waits for its controllers.

Sample k goes out; the plant waits for one message on each voltage topic; then it integrates
to (k+1) T and sends sample k+1. A pending sample that is not answered within
``resend_period`` (wall time) is re-sent with the same stamp, which controllers ignore if they
answered it already (a controller answers only once its command topic has a subscriber, so an
answer is never sent into a topic whose reader has not matched yet, and lost); after
``peer_timeout`` the node fails with an error naming the silent topic(s). A sample lost on
its way (a fault) cannot be answered: the amplifiers hold the last commands for that period
and the next sample follows at once, as in real time.
"""

from __future__ import annotations

import time
from typing import Any

from mm_msgs_py import topics
from mm_msgs_py.node_runtime import LogThrottle, PeerTimeoutError

LOST_BURST = 100  # lost samples skipped in one callback before yielding to the executor
MOTOR_TOPICS = (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND)


class Stepping:
    """What both time modes count for the plant's timing status (0 where a mode has none)."""

    resends = 0  # lockstep: samples sent again
    overruns = 0  # real time: ticks more than MAX_CATCHUP periods behind
    watchdog_trips = 0  # real time
    watchdog_active = False
    time_origin_ns = 0  # the node-clock stamp of plant t = 0 (lockstep: stamps are plant time)

    def __init__(self) -> None:
        self.late_commands = [0, 0]  # real time: periods whose newest command was old


class LockstepStepping(Stepping):
    """Steps the plant node ``node`` once both commands answered the present sample."""

    def __init__(self, node: Any, resend_period: float, peer_timeout: float) -> None:
        super().__init__()
        self.node = node
        self.resend_period = resend_period
        self.peer_timeout = peer_timeout
        self.answers: list[float | None] = [None, None]  # to the pending sample, per motor
        self.held = [0.0, 0.0]  # the last commands, held over a lost sample
        self.resends_for_sample = 0
        self.sent_wall = 0.0  # monotonic time the pending sample went out
        self._lost_in_a_row = 0
        self._lost_pending = False  # a burst of lost samples to go on with
        self._second_controller_log = LogThrottle(5.0)

    def start(self) -> None:
        self.node.publish_sample()

    def sample_out(self, resend: bool) -> None:
        """A sample (or the pending one again) is going out now."""
        if not resend:
            self.resends_for_sample = 0
            self.sent_wall = time.monotonic()

    def sample_released(self) -> None:
        self.sent_wall = time.monotonic()

    def on_command(self, motor: int, volts: float, arrived: float) -> None:
        node = self.node
        if not node.started or node.finished:
            return
        if self.answers[motor] is not None:
            name = ("micro", "macro")[motor]
            if self._second_controller_log.due():
                node.get_logger().warning(
                    f"two {name} commands for one sample: is a second controller publishing?"
                    + self._second_controller_log.and_more()
                )
        self.answers[motor] = volts
        if None not in self.answers:
            v_m, v_M = self.answers
            self.answers = [None, None]
            self.held = [v_m, v_M]  # held over a period whose sample is lost
            node.advance(v_m, v_M)
            if not node.finished:
                node.publish_sample()

    def after_emit(self, answerable: bool) -> None:
        """After a sample went out: if its feedback was lost, nobody can answer it."""
        if answerable:
            self._lost_in_a_row = 0
            return
        self._lost_in_a_row += 1
        if self._lost_in_a_row >= LOST_BURST:  # yield to the executor; supervise goes on
            self._lost_in_a_row = 0
            self._lost_pending = True
            return
        self._skip_lost_sample()

    def _skip_lost_sample(self) -> None:
        self.node.advance(*self.held)
        if not self.node.finished:
            self.node.publish_sample()

    def supervise(self, now: float) -> None:
        """Called from the node's wall-clock timer once running: go on after a burst of
        lost samples, re-send an unanswered sample, fail after ``peer_timeout``."""
        node = self.node
        if self._lost_pending:
            self._lost_pending = False
            self._skip_lost_sample()
            return
        if node.gated:
            return
        waited = now - self.sent_wall
        if waited > self.peer_timeout:
            silent = [
                node.resolve_topic_name(topic)
                for topic, answer in zip(MOTOR_TOPICS, self.answers, strict=True)
                if answer is None
            ]
            raise PeerTimeoutError(
                f"mm_plant: no answer to the sample at plant t={node.plant.time:.3f} s for "
                f"{waited:.1f} s on " + ", ".join(silent)
            )
        if waited > self.resend_period * (1 + self.resends_for_sample):
            self.resends += 1
            self.resends_for_sample += 1
            node.publish_sample(resend=True)
