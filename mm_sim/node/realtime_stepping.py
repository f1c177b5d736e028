"""Real-time stepping of the plant node: a wall-clock timer steps the plant.

The last command is held (zero-order hold); a period without a new command counts as late;
after ``watchdog_timeout`` without any command both amplifiers are zeroed until commands
return. Plant time k T is wall time w_k = (start) + k T: a late tick that catches up
integrates each period k -> k+1 with the commands received by w_(k+1) and decides the
watchdog there, as a tick on time would have (a stalled plant process does not apply a
command to the time it missed).
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

from mm_msgs_py.node_runtime import LogThrottle, without_timer_info
from mm_sim.node.lockstep_stepping import Stepping
from mm_sim.node.timing_window import TimingWindow

MAX_CATCHUP = 20  # most periods integrated in one late tick
COMMAND_HISTORY = 256  # commands kept per motor (one a period) for a catch-up


def command_history(arrived: float, volts: float = 0.0) -> deque[tuple[float, float]]:
    """(wall arrival, volts) of one motor's recent commands, oldest first."""
    return deque([(arrived, volts)], maxlen=COMMAND_HISTORY)


class RealtimeStepping(Stepping):
    """Steps the plant node ``node`` on the wall clock, every ``period`` s."""

    def __init__(self, node: Any, period: float, watchdog_timeout: float) -> None:
        super().__init__()
        self.node = node
        self.period = period
        self.watchdog_timeout = watchdog_timeout
        # per motor: the first command is in force at the wall time of the last period
        # integrated, the last one is the newest command
        self.commands = [command_history(time.monotonic()) for _ in range(2)]
        self.start_wall = 0.0  # monotonic time of sample 0
        self._timer: Any = None
        self._overrun_log = LogThrottle(5.0)
        self.window = TimingWindow(period)  # what plant/diagnostics reports per window

    def start(self) -> None:
        now = time.monotonic()
        self.start_wall = now
        self.time_origin_ns = self.node.get_clock().now().nanoseconds
        # the newest commands before sample 0 count as received then
        self.commands = [command_history(now, c[-1][1]) for c in self.commands]
        self._timer = self.node.create_timer(
            self.period, without_timer_info(self.tick), clock=self.node.steady
        )
        self.node.publish_sample()

    def sample_out(self, resend: bool) -> None:
        """(Real time never waits for an answer: the window notes when it went out.)"""
        self.window.sample_sent(time.monotonic())

    def sample_released(self) -> None:
        """(Nothing to do.)"""

    def on_command(self, motor: int, volts: float, arrived: float) -> None:
        self.commands[motor].append((arrived, volts))
        self.window.command(motor, arrived)

    def after_emit(self, answerable: bool) -> None:
        """(A lost sample is simply not answered: the next tick comes on the clock.)"""

    def supervise(self, now: float) -> None:
        """(The timer does it all.)"""

    def tick(self) -> None:
        """Catch up with the wall clock: every period due since the last tick is integrated
        (a late tick does not slow plant time down); only the newest sample is published.
        More than MAX_CATCHUP periods behind counts as an overrun.

        Each period k -> k+1 gets the commands in force at its wall time w_(k+1) (the time
        of the tick that would have integrated it), and the watchdog is decided there: in a
        catch-up after a stall of this process, commands that arrived after w_(k+1) do not
        reach back to period k. The newest period of a tick on time takes the commands
        received by now, as a single-period tick always has."""
        node = self.node
        if node.finished:
            return
        now = time.monotonic()
        period = self.period
        due = math.floor((now - self.start_wall) / period) - node.plant.step_index
        if due <= 0:
            return
        behind = due > MAX_CATCHUP
        if behind:
            self.overruns += 1
            if self._overrun_log.due():
                node.get_logger().warning(
                    f"real time overrun: {due} periods behind" + self._overrun_log.and_more()
                )
            due = MAX_CATCHUP
        for motor, commands in enumerate(self.commands):
            if now - commands[-1][0] > period * 1.5:  # the newest command is old
                self.late_commands[motor] += 1
        fresh = [0, 0]
        for step in range(due):
            if step == due - 1 and not behind:
                wall = now
            else:
                wall = self.start_wall + (node.plant.step_index + 1) * period
            volts = self.commands_in_force(wall)
            for motor, commands in enumerate(self.commands):  # (the one in force is first)
                fresh[motor] += wall - commands[0][0] <= period * 1.5
            node.advance(*volts)
            if node.finished:
                return
            if step < due - 1:
                node.faults.observe(node.plant.feedback)  # measured, never sent
        self.window.tick(due, (fresh[0], fresh[1]))
        node.publish_sample()

    def commands_in_force(self, wall: float) -> tuple[float, float]:
        """The voltages for the period integrated at wall time ``wall`` (which only
        increases from call to call): each motor's last command received by then, or 0 V on
        both while the watchdog is active (either command older than the timeout there).
        Commands older than the one in force are dropped. (Should more than COMMAND_HISTORY
        commands have arrived since, the oldest kept one stands in, as fresh.)"""
        for commands in self.commands:
            while len(commands) > 1 and commands[1][0] <= wall:
                commands.popleft()
        (t_m, v_m), (t_M, v_M) = (commands[0] for commands in self.commands)
        if wall - t_m > self.watchdog_timeout or wall - t_M > self.watchdog_timeout:
            if not self.watchdog_active:
                self.watchdog_active = True
                self.watchdog_trips += 1
                self.node.get_logger().warning("watchdog: no commands, amplifiers zeroed")
            return 0.0, 0.0
        if self.watchdog_active:
            self.watchdog_active = False
            self.node.get_logger().info("watchdog: commands back, amplifiers resume")
        return v_m, v_M
