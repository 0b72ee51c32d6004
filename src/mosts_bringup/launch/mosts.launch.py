"""The MOSTS node graph: simulated plant (default) or the hardware driver, one switch.

    ros2 launch mosts_sim mosts.launch.py                       # simulation
    ros2 launch mosts_sim mosts.launch.py hardware:=true port:=/dev/ttyACM0
    ros2 launch mosts_sim mosts.launch.py mission:=/path/to/mission.yaml

Arguments: hardware, port, use_sim_time, params_file, mission, rate, real_time_factor,
record, bag, loopback_udp (default true: the graph's processes run Fast DDS over UDP on
127.0.0.1 without shared memory, config/fastdds_localhost_udp.xml says why; false for a
graph spread over several computers, or your own profile). The graph: hardware
interface (mosts_sim/plant or mosts_driver/driver), scvt_control/shift_controller,
variator_planner, pivot_sequencer and (record:=true) recorder. With mission:=<file> the
mission is sent to the planner's follow_mission action (`ros2 action send_goal ...
--feedback`) once the graph has had 5 s to come up.
"""
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, ExecuteProcess, SetEnvironmentVariable,
                            TimerAction)
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import LifecycleNode, Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    hardware = LaunchConfiguration('hardware')
    use_sim_time = LaunchConfiguration('use_sim_time')
    params_file = LaunchConfiguration('params_file')
    mission = LaunchConfiguration('mission')
    rate = LaunchConfiguration('rate')
    rtf = LaunchConfiguration('real_time_factor')
    record = LaunchConfiguration('record')
    bag = LaunchConfiguration('bag')
    port = LaunchConfiguration('port')

    def cfg(name):
        return PathJoinSubstitution([FindPackageShare('mosts_bringup'), 'config', name])

    # On hardware there is no /clock: simulated time only makes sense with the plant.
    sim_time_hw = {'use_sim_time': PythonExpression(["'", use_sim_time, "' == 'true' and '",
                                                      hardware, "' != 'true'"])}

    return LaunchDescription([
        DeclareLaunchArgument('hardware', default_value='false',
                              description='true: mosts_driver on the serial port; false: simulated plant'),
        DeclareLaunchArgument('port', default_value='/dev/ttyACM0',
                              description='serial port of the robot microcontroller (hardware:=true)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock published by the plant (simulation only)'),
        DeclareLaunchArgument('params_file', default_value=PathJoinSubstitution([FindPackageShare('scvt_core'), 'config', 'mosts.yaml']),
                              description='physical parameters (ROS 2 parameter file, /** section)'),
        DeclareLaunchArgument('mission', default_value='',
                              description='mission YAML to start once the graph is up (empty: none)'),
        DeclareLaunchArgument('rate', default_value='1000.0',
                              description='shift-controller loop rate [Hz]'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0',
                              description='simulation speed as a multiple of real time'),
        DeclareLaunchArgument('record', default_value='false',
                              description='record the run to a rosbag2 (MCAP) bag'),
        DeclareLaunchArgument('bag', default_value='mosts_bag',
                              description='output bag directory for record:=true'),
        DeclareLaunchArgument('loopback_udp', default_value='true',
                              description='Fast DDS over UDP on 127.0.0.1, no shared memory '
                                          '(config/fastdds_localhost_udp.xml)'),
        # before any process: the profile applies with SYSTEM_DEFAULT discovery only
        SetEnvironmentVariable('FASTRTPS_DEFAULT_PROFILES_FILE',
                               cfg('fastdds_localhost_udp.xml'),
                               condition=IfCondition(LaunchConfiguration('loopback_udp'))),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SYSTEM_DEFAULT',
                               condition=IfCondition(LaunchConfiguration('loopback_udp'))),

        Node(package='mosts_sim', executable='plant', name='plant', output='screen',
             condition=UnlessCondition(hardware),
             parameters=[params_file, cfg('plant.yaml'),
                         {'use_sim_time': False, 'publish_clock': use_sim_time,
                          'real_time_factor': rtf}]),
        LifecycleNode(package='mosts_driver', executable='driver', name='driver',
                      namespace='', output='screen', condition=IfCondition(hardware),
                      parameters=[params_file, cfg('driver.yaml'),
                                  {'port': port, 'autostart': True}]),

        Node(package='scvt_control', executable='shift_controller', name='shift_controller',
             output='screen',
             parameters=[params_file, cfg('shift_controller.yaml'),
                         sim_time_hw, {'rate': rate}]),
        Node(package='scvt_control', executable='pivot_sequencer', name='pivot_sequencer',
             output='screen',
             parameters=[params_file, cfg('pivot_sequencer.yaml'), sim_time_hw]),
        Node(package='scvt_control', executable='variator_planner', name='variator_planner',
             output='screen',
             parameters=[params_file, cfg('variator_planner.yaml'), sim_time_hw]),
        Node(package='mosts_analysis', executable='recorder', name='recorder', output='screen',
             condition=IfCondition(record),
             parameters=[cfg('recorder.yaml'), sim_time_hw, {'output': bag}]),
        TimerAction(period=5.0, condition=IfCondition(PythonExpression(["'", mission, "' != ''"])),
                    actions=[ExecuteProcess(
                        cmd=['ros2', 'action', 'send_goal', '--feedback', '/follow_mission',
                             'scvt_msgs/action/FollowMission',
                             ['{mission_file: "', mission, '"}']],
                        output='screen')]),
    ])
