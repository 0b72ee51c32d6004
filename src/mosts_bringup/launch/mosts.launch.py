"""
The MOSTS node graph: simulated plant (default) or the hardware driver, one switch.

    ros2 launch mosts_bringup mosts.launch.py                       # simulation
    ros2 launch mosts_bringup mosts.launch.py hardware:=true port:=/dev/ttyACM0
    ros2 launch mosts_bringup mosts.launch.py record:=true mission:=<mission.yaml>

The arguments, the nodes and their parameters come from mosts_bringup.graph, which the
launcher of `make demo` builds the same graph from. Every node gets its name and the
namespace, the physical parameters, its own file, then the launch arguments' overrides
(filed by launch_ros under the node's full name: they win over the files). With
hardware:=true the driver and the shift controller share one process (compose:=true,
the default), started without a name. An unknown
argument or an invalid namespace stops the launch with the reason. robot_state_publisher
starts with the robot description when that package is installed.
"""
import os
import tempfile

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, ExecuteProcess, OpaqueFunction,
                            SetEnvironmentVariable, TimerAction)
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from mosts_bringup import graph
from mosts_bringup.description import urdf
from scvt_core.params import load_parameters
import yaml


def _share(package):
    return get_package_share_directory(package)


def _setup(context):
    args = graph.resolve({k: v for k, v in context.launch_configurations.items()
                          if not k.startswith('_')})
    files = graph.Files.for_args(_share, args)
    actions = []
    for proc in graph.processes_for(args):
        if proc.host:
            # unnamed (a __node remap would rename every node in it); the overrides in a
            # file, each node's under its full name (graph.Process.override_document)
            with tempfile.NamedTemporaryFile('w', prefix=f'{proc.name}_', suffix='.yaml',
                                             delete=False) as fh:
                yaml.safe_dump(proc.override_document(args['namespace']), fh)
            actions.append(Node(package=proc.package, executable=proc.executable,
                                namespace=args['namespace'], output='screen',
                                parameters=[*proc.params_files(files), fh.name]))
            continue
        spec, overrides = proc.nodes[0]
        kind = LifecycleNode if spec.lifecycle else Node
        actions.append(kind(package=spec.package, executable=spec.executable, name=spec.name,
                            namespace=args['namespace'], output='screen',
                            parameters=[*files.of(spec), overrides]))
    try:
        _share('robot_state_publisher')
        description = urdf(load_parameters(files.physical_file()))
        actions.append(Node(package='robot_state_publisher', executable='robot_state_publisher',
                            name='robot_state_publisher', namespace=args['namespace'],
                            output='screen', parameters=[{'robot_description': description}]))
    except PackageNotFoundError:
        pass
    if args['mission']:
        ns = args['namespace'].rstrip('/')
        actions.append(TimerAction(period=5.0, actions=[ExecuteProcess(
            cmd=['ros2', 'action', 'send_goal', '--feedback', f'{ns}/follow_mission',
                 'scvt_msgs/action/FollowMission', f'{{mission_file: "{args["mission"]}"}}'],
            output='screen')]))
    return actions


def generate_launch_description():
    loopback = IfCondition(LaunchConfiguration('loopback_udp'))
    profile = os.path.join(_share('mosts_bringup'), 'config', 'fastdds_localhost_udp.xml')
    return LaunchDescription([
        *[DeclareLaunchArgument(name, default_value=a.default, description=a.description,
                                **({'choices': list(a.choices)} if a.choices else {}))
          for name, a in graph.ARGUMENTS.items()],
        # before any process: the profile applies with SYSTEM_DEFAULT discovery only
        SetEnvironmentVariable('FASTRTPS_DEFAULT_PROFILES_FILE', profile, condition=loopback),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SYSTEM_DEFAULT',
                               condition=loopback),
        OpaqueFunction(function=_setup),
    ])
