"""The rig graph for ``ros2 launch hexabio_bringup rig.launch.py`` on a full ROS 2 install.

    ros2 launch hexabio_bringup rig.launch.py [namespace:=rig2] [clock:=lockstep]
        [controller:=siso] [rig:=FILE] [sim_params:=FILE] [specimen:=FILE] [record:=DIR]
        [view:=true] [foxglove:=true]

The same nodes, parameters and namespace as ``hexabio graph`` with the same options (both
take them from hexabio_bringup.graph.default_specs; tests/test_ros_conventions.py checks it):
sim_rig, sensing_frame_estimator, leg_servo, and the recorder when ``record`` names a bag
directory, rig_view (/tf and the rig's markers) with ``view:=true``, the Foxglove bridge
with ``foxglove:=true``. Defaults as ``hexabio graph``'s: the root namespace and the wall clock.

``rig_nodes`` is plain Python (no ``launch`` import: the PyPI wheels this project runs on
have no ``launch`` package, so the test calls it and loads the file with a stub of the few
launch classes it uses).
"""
from __future__ import annotations

from hexabio_bringup.graph import full_namespace, graph_arguments, graph_specs, namespace_remaps

# launch argument -> (default, description); as hexabio graph's options
ARGUMENTS = {
    'namespace': ('', "ROS namespace of the rig's nodes and topics ('' = the root)"),
    'clock': ('realtime', "'realtime' (the wall clock) or 'lockstep' (simulation time)"),
    'controller': ('', "leg_servo's controller ('' = its default)"),
    'rig': ('', "rig YAML file ('' = the default rig)"),
    'sim_params': ('', 'simulation parameters YAML file'),
    'specimen': ('', 'specimen YAML file'),
    'record': ('', "record a bag to this directory ('' = no recorder)"),
    'view': ('false', "'true': also rig_view (/tf, /tf_static, the rig's markers for RViz)"),
    'foxglove': ('false', "'true': also foxglove_bridge (the Foxglove app: ws://localhost:8765)"),
}


def rig_nodes(namespace: str = '', clock: str = 'realtime', controller: str = '',
              rig: str = '', sim_params: str = '', specimen: str = '',
              record: str = '', view: str = 'false',
              foxglove: str = 'false') -> list[dict]:
    """The graph's nodes as launch_ros ``Node`` keyword arguments: ``hexabio graph``'s
    (graph_arguments -> graph_specs) with the same options."""
    argv = ['--namespace', namespace, '--clock', clock, '--controller', controller,
            '--rig', rig, '--sim-params', sim_params, '--specimen', specimen,
            '--record', record] + [f'--{flag}' for flag, value in (('view', view),
                                                                    ('foxglove', foxglove))
                                   if value.lower() in ('true', '1')]
    ns = full_namespace(namespace)
    return [{'package': s.package, 'executable': s.executable, 'name': s.node_name,
             'namespace': ns, 'parameters': [dict(s.parameters)],
             'remappings': namespace_remaps(ns), 'output': 'screen'}
            for s in graph_specs(graph_arguments(argv))]


def _nodes(context):
    """OpaqueFunction: the launch arguments' values -> Node actions."""
    # launch and launch_ros: on use, only ros2 launch has them (see the module docstring)
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    values = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS}
    return [Node(**kwargs) for kwargs in rig_nodes(**values)]


def generate_launch_description():
    # launch: on use, only ros2 launch has it (see the module docstring)
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    return LaunchDescription(
        [DeclareLaunchArgument(k, default_value=d, description=text)
         for k, (d, text) in ARGUMENTS.items()] + [OpaqueFunction(function=_nodes)])
