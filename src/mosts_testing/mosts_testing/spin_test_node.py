"""
Test-only node for scvt_ros.spin.run_node.

Run as ``python -m mosts_testing.spin_test_node [--fatal] [--ros-args ...]``.

The node ``spin_test`` serves the action ``spin_test/wait`` (scvt_msgs/SwitchMode as a
stand-in type): each goal is a coroutine that awaits a future nothing completes but
``safe_stop()``, which then aborts the goal with the message ``shutting down``;
``stopped()`` is true once no goal is left. It logs ``executor <class name>`` once it
spins. ``--fatal``: the constructor raises ValueError (a fatal start-up error).
``--poll SECONDS``: run_node's poll period (no callback runs for that long while idle).
"""
from __future__ import annotations

import sys

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future

from scvt_msgs.action import SwitchMode
from scvt_ros.spin import run_node

ACTION = 'spin_test/wait'
FATAL_MESSAGE = 'spin_test: refusing to start (test of a fatal start-up error)'
SHUTDOWN_MESSAGE = 'shutting down'


class SpinTestNode(Node):

    def __init__(self, fatal: bool = False):
        super().__init__('spin_test')
        if fatal:
            raise ValueError(FATAL_MESSAGE)
        self._waiting: list = []          # the futures the running goals await
        ActionServer(self, SwitchMode, ACTION, execute_callback=self._execute,
                     goal_callback=lambda _goal: GoalResponse.ACCEPT,
                     cancel_callback=lambda _goal: CancelResponse.REJECT)
        self.get_logger().info('spin_test ready')

    async def _execute(self, goal_handle):
        fut = Future()
        self._waiting.append(fut)
        self.get_logger().info('goal waiting')
        try:
            message = await fut
        finally:
            self._waiting.remove(fut)
        result = SwitchMode.Result(success=False, message=message)
        goal_handle.abort()
        return result

    def safe_stop(self) -> None:
        for fut in self._waiting:
            if not fut.done():
                fut.set_result(SHUTDOWN_MESSAGE)

    def stopped(self) -> bool:
        return not self._waiting


def _report_executor(node) -> None:
    node.get_logger().info(f'executor {type(node.executor).__name__}')


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    fatal = '--fatal' in argv
    args = [a for a in argv if a != '--fatal']
    kwargs = {}
    if '--poll' in args:
        i = args.index('--poll')
        kwargs['poll'] = float(args[i + 1])
        del args[i:i + 2]
    return run_node(lambda: SpinTestNode(fatal), 'spin_test', args,
                    before_spin=_report_executor, **kwargs)


if __name__ == '__main__':
    sys.exit(main())
