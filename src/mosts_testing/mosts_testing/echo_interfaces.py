"""
Test peer: republishes every scvt_msgs type it receives (separate process).

For each message type T (messages, and the Request/Response/Goal/Result/Feedback parts
of services and actions) it subscribes `echo/in/T` and publishes what it got on
`echo/out/T`. It also serves `echo/set_plant_state` (scvt_msgs/SetPlantState), answering
with success and a message that echoes the request.
"""
import importlib

from mosts_testing import interface_doc as gen
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def all_types():
    out = []
    for kind, name, _ in gen.interfaces():
        cls = getattr(importlib.import_module(f'scvt_msgs.{kind}'), name)
        if kind == 'msg':
            out.append((name, cls))
        elif kind == 'srv':
            out += [(f'{name}_Request', cls.Request), (f'{name}_Response', cls.Response)]
        else:
            out += [(f'{name}_{p}', getattr(cls, p)) for p in ('Goal', 'Result', 'Feedback')]
    return out


class Echo(Node):

    def __init__(self):
        super().__init__('interface_echo')
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self._pubs = {}
        for name, cls in all_types():
            pub = self.create_publisher(cls, f'echo/out/{name}', qos)
            self._pubs[name] = pub
            self.create_subscription(cls, f'echo/in/{name}', pub.publish, qos)
        from scvt_msgs.srv import SetPlantState
        self.create_service(SetPlantState, 'echo/set_plant_state', self._srv)
        self.get_logger().info('echo ready')

    def _srv(self, req, resp):
        resp.success = True
        resp.message = f'{req.variator_angle!r} {req.x!r} {req.yaw!r}'
        return resp


def main():
    rclpy.init()
    node = Echo()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
