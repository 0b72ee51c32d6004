"""
The emulated MOSTS microcontroller.

The firmware model (emulator), its fault injection (faults), its pseudo-terminal and
fault-control socket (port) and the ``mcu_emulator`` command (cli).
"""
from .emulator import EmulatorOptions, KinematicPlant, make_plant, McuEmulator, PlantAdapter
from .faults import FaultInjector
from .port import control_request, EmulatorRunner, PtyPort

__all__ = ['EmulatorOptions', 'KinematicPlant', 'McuEmulator', 'PlantAdapter', 'make_plant',
           'FaultInjector', 'EmulatorRunner', 'PtyPort', 'control_request']
