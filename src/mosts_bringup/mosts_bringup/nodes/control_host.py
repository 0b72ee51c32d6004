"""
control_host: the hardware driver and the shift controller in one process.

The driver's I/O tick hands each newest sample to the shift controller's step, whose
command goes straight back to the driver's link: the state-to-command path never
crosses the middleware or another process's scheduling. Both stay the nodes they are
alone (``driver``, ``shift_controller``: their names, parameters, services, the
driver's lifecycle), and ``scvt/state``, ``motor/state``, ``scvt/shift_command`` and
``shift_controller/status`` still carry every state and command for the recorder. One
executor serves both. Parameter files apply as in any process: the ``/**/driver`` and
``/**/shift_controller`` sections to their node; no ``__node`` remap may be given (it
would rename both).
"""
from mosts_driver.nodes.driver import MostsDriver
from scvt_control.nodes.shift_controller import ShiftController
from scvt_ros.spin import run_nodes


def _nodes():
    driver, controller = MostsDriver(), ShiftController()
    controller.host(driver.take_shift_command)
    driver.host(controller.on_sample)
    # stop order: the controller's HOLD first, then the driver's safe command
    return controller, driver


def main(args=None):
    return run_nodes(_nodes, 'control_host', args, before_spin=lambda nodes: nodes[1].start())


if __name__ == '__main__':
    main()
