"""
control_host, sim_control_host: a hardware interface and the shift controller in one process.

``control_host`` hosts the hardware driver, ``sim_control_host`` the simulated plant.
The interface's tick hands each sample it publishes to the shift controller's step,
whose command goes straight back to the interface: the state-to-command path never
crosses the middleware or another process's scheduling. Both stay the nodes they are
alone (``driver`` or ``plant``, and ``shift_controller``: their names, parameters,
services, the driver's lifecycle), and ``scvt/state``, ``motor/state``,
``scvt/shift_command`` and ``shift_controller/status`` still carry every state and
command for the recorder. One executor serves both. Parameter files apply as in any
process: the ``/**/driver`` (or ``/**/plant``) and ``/**/shift_controller`` sections to
their node; no ``__node`` remap may be given (it would rename both).
"""
from mosts_driver.nodes.driver import MostsDriver
from mosts_sim.nodes.plant import PlantNode
from scvt_control.nodes.shift_controller import ShiftController
from scvt_ros.spin import run_nodes


def _nodes(interface_factory):
    interface, controller = interface_factory(), ShiftController()
    controller.host(interface.take_shift_command)
    interface.host(controller.on_sample)
    # stop order: the controller's HOLD first, then the interface's safe command
    return controller, interface


def main(args=None):
    return run_nodes(lambda: _nodes(MostsDriver), 'control_host', args,
                     before_spin=lambda nodes: nodes[1].start())


def main_sim(args=None):
    return run_nodes(lambda: _nodes(PlantNode), 'sim_control_host', args)


if __name__ == '__main__':
    main()
