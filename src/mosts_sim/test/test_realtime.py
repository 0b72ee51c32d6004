"""mosts_sim.realtime: steps due on the wall clock, commands applied at their arrival."""
from mosts_sim.realtime import Answers, RealTimeStepper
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


def test_an_answer_after_a_wait_lets_the_plant_step_on():
    """
    The controller answers the last state after the plant waited for it: the limit moves on.

    The wait restarts the wall/sim reference, so the state's stamp mapped back through it
    would give an earlier simulated time and the plant would wait on until wait_limit.
    """
    sim, answers = Sim(), Answers()
    rt = RealTimeStepper(0.0, 0.0, max_steps=100)
    lag, wait_limit = 0.008, 0.1
    epoch = 1.8e9                                    # wall stamps as the plant publishes them
    stamps = []

    def tick(wall):
        n = rt.advance(sim.t, 0.001, wall, sim.step, answers.limit(wall, lag, wait_limit))
        if n:
            stamps.append(epoch + rt.wall_time_at(sim.t))
            answers.published(stamps[-1], sim.t)
        return n

    assert tick(0.004) == 4                          # the first state: no answer yet
    answers.answered(stamps[-1], 0.0045)             # the state of 4 ms answered
    assert tick(0.008) == 4                          # up to 8 ms: 4 ms + lag 8 ms allows it
    assert tick(0.020) == 4                          # 12 ms, no further: waits
    assert rt.waits == 1
    assert tick(0.030) == 0                          # still waiting for the controller
    # mapped back through the reference the waits restarted, its stamp reads earlier
    assert rt.sim_time_at(stamps[-1] - epoch) < 0.012 - 0.004
    answers.answered(stamps[-1], 0.031)              # the state it waits with (12 ms)
    assert tick(0.034) == 4                          # the answer frees it at once
    assert sim.t == pytest.approx(0.016)


def test_answers_ignore_stamps_the_plant_did_not_publish():
    answers = Answers()
    answers.published(100.004, 0.004)
    answers.answered(55.0, 1.0)                      # another clock's stamp
    assert answers.limit(1.0, 0.008, 0.1) is None
    answers.answered(100.004, 1.0)
    assert answers.limit(1.05, 0.008, 0.1) == pytest.approx(0.012)
    assert answers.limit(1.2, 0.008, 0.1) is None    # the controller silent for > 0.1 s
    assert answers.limit(1.05, 0.0, 0.1) is None     # no lag: no limit
