"""
Shift control of the S-CVT (paper §4, eqs. 15-28).

The feedback-linearizing law, the supervisor that decides HOLD or FORCE, the force
estimate from the motor and the output shafts, the per-state loop the shift_controller
node runs, and the paper's tracking test.
"""
from .estimator import (FilteredDerivative, ForceEstimate, ForceEstimator,
                        METHODS as ESTIMATOR_METHODS)
from .law import (advance_reference, CASE_A, CASE_B, CASES, ControlOutput, Gains,
                  gains_from_natural_frequency, ShiftControlLaw, validate_gains)
from .loop import FORCE_SOURCES, LoopConfig, LoopStats, NEUTRAL_LOCKED, ShiftLoop, StepOutput
from .supervisor import CLOCK_MISMATCH, Decision, sample_time, ShiftSupervisor, SupervisorState
from .tracking import (PAPER_INITIAL_ANGLE, paper_reference, settling_time, simulate_shift,
                       SimulationResult)

__all__ = ['ESTIMATOR_METHODS', 'FilteredDerivative', 'ForceEstimate', 'ForceEstimator',
           'CASE_A', 'CASE_B', 'CASES', 'ControlOutput', 'Gains', 'ShiftControlLaw',
           'advance_reference', 'gains_from_natural_frequency', 'validate_gains',
           'FORCE_SOURCES', 'LoopConfig', 'LoopStats', 'NEUTRAL_LOCKED', 'ShiftLoop', 'StepOutput',
           'CLOCK_MISMATCH', 'Decision', 'ShiftSupervisor', 'SupervisorState', 'sample_time',
           'PAPER_INITIAL_ANGLE', 'SimulationResult', 'paper_reference', 'settling_time',
           'simulate_shift']
