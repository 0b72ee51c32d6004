"""
The simulated plant on a wall clock: which steps are due, and when a command applies.

Pure Python (no rclpy). The plant node integrates, at each timer tick, the simulated
time that is due at ``real_time_factor``; a command that arrived between two ticks
takes effect from the step at its arrival time, not at the next tick, as the robot's
microcontroller applies a command when it comes (the tick only batches the arithmetic).
A tick integrates at most ``max_steps`` steps: a starved plant falls behind real time
(the achieved factor is reported) instead of catching up in a burst on stale commands.

A controller that falls behind: with a ``limit`` the plant integrates no further than
that simulated time (the node gives the stamp of the state its newest shift command
answers plus ``max_command_lag``). The simulated world then waits for the controller,
as a co-simulation in lockstep does, but only once the controller is that far behind:
on a loaded host the simulation slows down instead of running the unstable open loop
(eq. 14) on an old force. A real robot does not wait; the simulation of the same
controller on a busy machine is then the controller's, not the host's.

Which state a command answers: the command carries the stamp of its state, and
:class:`Answers` keeps the simulated time of each stamp the plant published. A stamp is
never mapped back through the wall/sim reference: each wait restarts that reference, and
an old stamp would map to an earlier simulated time, so the plant would wait on for a
controller that has already answered.
"""
from __future__ import annotations

from collections import deque
import math
from typing import Callable

__all__ = ['Answers', 'RealTimeStepper']


class RealTimeStepper:
    """Simulated time against the wall clock, and the commands waiting for their step."""

    def __init__(self, sim_time: float, wall_time: float, real_time_factor: float = 1.0,
                 max_steps: int = 20):
        self._pending: deque = deque()       # (wall arrival time, apply)
        self.lagged_steps = 0
        self.waits = 0                       # ticks that waited for the controller
        self.retime(sim_time, wall_time, real_time_factor, max_steps)

    def retime(self, sim_time: float, wall_time: float, real_time_factor: float | None = None,
               max_steps: int | None = None) -> None:
        """Restart the wall/sim reference (start, pause, a rate change, falling behind)."""
        if real_time_factor is not None:
            if not (math.isfinite(real_time_factor) and real_time_factor > 0):
                raise ValueError(f'real_time_factor must be finite and > 0, got '
                                 f'{real_time_factor!r}')
            self.real_time_factor = float(real_time_factor)
        if max_steps is not None:
            if max_steps < 1:
                raise ValueError('max_steps must be >= 1')
            self.max_steps = int(max_steps)
        self._sim_ref, self._wall_ref = float(sim_time), float(wall_time)

    def sim_time_at(self, wall_time: float) -> float:
        """Return the simulated time due at ``wall_time``."""
        return self._sim_ref + (wall_time - self._wall_ref) * self.real_time_factor

    def wall_time_at(self, sim_time: float) -> float:
        return self._wall_ref + (sim_time - self._sim_ref) / self.real_time_factor

    def command(self, wall_time: float, apply: Callable[[], None]) -> None:
        """
        Queue a command that arrived at ``wall_time``.

        ``apply()`` runs before the first step that starts at or after its simulated arrival
        time.
        """
        self._pending.append((float(wall_time), apply))

    def advance(self, t: float, step: float, wall_now: float,
                do_step: Callable[[], float], limit: float | None = None) -> int:
        """
        Integrate from simulated time ``t`` up to what is due at ``wall_now``.

        Each step is ``do_step()`` (one step of ``step`` s; returns the new simulated time),
        each waiting command is applied before the first step that starts at or after its
        arrival, and the integration goes not past the simulated time ``limit`` (None: no
        limit). Return the number of steps taken.
        """
        n = int((self.sim_time_at(wall_now) - t) / step + 1e-9)
        if n > self.max_steps:
            self.lagged_steps += n - self.max_steps
            n = self.max_steps
            # fall behind rather than catch up later in a burst
            self.retime(t + n * step, wall_now)
        if limit is not None and n > 0:
            allowed = max(int((limit - t) / step + 1e-9), 0)
            if allowed < n:
                # wait for the controller: the simulated time pauses here
                self.waits += 1
                n = allowed
                self.retime(t + n * step, wall_now)
        pending = self._pending
        for _ in range(n):
            if pending:
                wall_t = self.wall_time_at(t) + 1e-9
                while pending and pending[0][0] <= wall_t:
                    pending.popleft()[1]()
            t = do_step()
        return n


class Answers:
    """The states the plant published, and the newest one a shift command answered."""

    def __init__(self, keep: int = 1024):
        self._published: deque = deque(maxlen=keep)    # (stamp, simulated time), in order
        self._newest: tuple[float, float] | None = None  # (simulated time, wall arrival)

    def published(self, stamp: float, sim_time: float) -> None:
        """Note a state published with ``stamp`` at simulated time ``sim_time``."""
        self._published.append((float(stamp), float(sim_time)))

    def sim_time_of(self, stamp: float, tolerance: float = 1e-5) -> float | None:
        """Return the simulated time of a published stamp (None: not one of the kept)."""
        for s, t in reversed(self._published):     # an answer is to a recent state
            if abs(s - stamp) <= tolerance:
                return t
            if s < stamp - tolerance:
                return None
        return None

    def answered(self, stamp: float, wall_time: float) -> None:
        """Note a command that answers the state of ``stamp`` and arrived at ``wall_time``."""
        t = self.sim_time_of(stamp) if stamp > 0.0 else None
        if t is not None and (self._newest is None or t >= self._newest[0]):
            self._newest = (t, float(wall_time))

    def limit(self, wall_now: float, lag: float, wait_limit: float) -> float | None:
        """
        Return the simulated time the plant may integrate to (None: no limit).

        That is the newest answered state plus ``lag``; no limit when ``lag`` <= 0, before
        the first answer, or once the controller has been silent ``wait_limit`` (wall).
        """
        if lag <= 0.0 or self._newest is None:
            return None
        t, wall = self._newest
        if wall_now - wall > wait_limit:
            return None
        return t + lag
