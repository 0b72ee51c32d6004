"""mosts_sim.realtime: steps due on the wall clock, commands applied at their arrival."""
from mosts_sim.realtime import RealTimeStepper
import pytest


class Sim:

    def __init__(self):
        self.t = 0.0
        self.force = 0.0
        self.log = []

    def step(self):
        self.log.append((round(self.t, 6), self.force))
        self.t += 0.001
        return self.t


def test_due_steps_follow_the_wall_clock_and_the_factor():
    sim = Sim()
    rt = RealTimeStepper(0.0, 10.0, real_time_factor=2.0, max_steps=100)
    assert rt.advance(sim.t, 0.001, 10.004, sim.step) == 8     # 4 ms wall = 8 ms sim
    assert rt.advance(sim.t, 0.001, 10.004, sim.step) == 0


def test_a_command_applies_from_the_step_at_its_arrival_not_the_next_tick():
    sim = Sim()
    rt = RealTimeStepper(0.0, 0.0, max_steps=100)
    rt.command(0.0021, lambda: setattr(sim, 'force', 1.0))     # between two ticks
    rt.advance(sim.t, 0.001, 0.004, sim.step)
    assert [f for _, f in sim.log] == [0.0, 0.0, 0.0, 1.0]     # from the step at 3 ms


def test_a_starved_plant_falls_behind_and_late_commands_still_apply():
    sim = Sim()
    rt = RealTimeStepper(0.0, 0.0, max_steps=20)
    rt.command(0.05, lambda: setattr(sim, 'force', 2.0))
    assert rt.advance(sim.t, 0.001, 0.1, sim.step) == 20       # 100 ms due, 20 taken
    assert rt.lagged_steps == 80
    assert sim.force == 2.0                                    # arrived before 'now'
    # the reference restarted: the next tick integrates what is due from now on
    assert rt.advance(sim.t, 0.001, 0.104, sim.step) == 4


def test_bad_factor_is_refused():
    with pytest.raises(ValueError):
        RealTimeStepper(0.0, 0.0, real_time_factor=0.0)


def test_a_late_controller_makes_the_simulation_wait_then_it_runs_in_real_time():
    """
    A late controller makes the simulation wait; then it runs in real time, without a burst.

    With a limit (the answered state's time + max_command_lag) the plant integrates no further:
    the simulated time pauses there, and once the limit moves on it runs from the wall time of
    the wait at the real-time rate, without a burst.
    """
    sim = Sim()
    rt = RealTimeStepper(0.0, 0.0, max_steps=100)
    assert rt.advance(sim.t, 0.001, 0.004, sim.step, limit=0.008) == 4
    assert rt.advance(sim.t, 0.001, 0.012, sim.step, limit=0.008) == 4    # 8 due, 4 allowed
    assert rt.waits == 1 and sim.t == pytest.approx(0.008)
    assert rt.advance(sim.t, 0.001, 0.020, sim.step, limit=0.008) == 0    # still waiting
    assert rt.waits == 2
    # the command came: from the wall time of the last wait on, in real time
    assert rt.advance(sim.t, 0.001, 0.024, sim.step, limit=0.030) == 4
    assert rt.advance(sim.t, 0.001, 0.024, sim.step, limit=None) == 0
    assert rt.waits == 2
