"""The emulated MOSTS microcontroller: the firmware model (emulator), its fault
injection (faults), its pseudo-terminal and fault-control socket (port) and the
``mcu_emulator`` command (cli)."""
from .emulator import EmulatorOptions, KinematicPlant, McuEmulator, PlantAdapter, make_plant
from .faults import FaultInjector
from .port import EmulatorRunner, PtyPort, control_request

__all__ = ['EmulatorOptions', 'KinematicPlant', 'McuEmulator', 'PlantAdapter', 'make_plant',
           'FaultInjector', 'EmulatorRunner', 'PtyPort', 'control_request']
