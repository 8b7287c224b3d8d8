"""Every stream of the rig graph: name, type, frame and rate, in one table.

Nodes publish and subscribe by these names, the recorder and the offline runner write
these types, reports read these topics. Names are relative (REP 144 style): a node's
namespace moves its topics, so ``-r __ns:=/rig2`` (or ``hexabio graph --namespace rig2``)
puts legs/state on /rig2/hexabio/legs/state and two rigs share a network. In the root
namespace they resolve to ``TOPICS``, the names the bags and their readers use. Two stay
absolute by ROS convention: /diagnostics (what rqt_robot_monitor and
diagnostic_aggregator read; a status names its node's namespace) and the clock, relative
here so that a namespaced sim_rig publishes /<ns>/clock (its graph remaps the other
nodes' /clock to it: ``hexabio_bringup.graph.namespace_remaps``).
"""
from __future__ import annotations

from dataclasses import dataclass

NS = '/hexabio'  # the namespace of the streams in the root namespace

FRAMES = {'base': 'base', 'platform': 'platform', 'load_cell': 'load_cell',
          'specimen_cor': 'specimen_cor'}


@dataclass(frozen=True)
class Stream:
    """One topic of the graph.

    Attributes
    ----------
    name : str
        Relative name (absolute for /diagnostics).
    type : str
        ROS type, ``package/msg/Name``.
    frame_id : str
        The header's frame ('' when the message has no frame or it varies).
    rate : float or None
        Nominal rate, Hz; None for a stream on change (events, faults).
    recorded : bool
        Whether trials record it (the offline runner writes the same set).
    """

    name: str
    type: str
    frame_id: str = ''
    rate: float | None = None
    recorded: bool = False

    @property
    def topic(self) -> str:
        """The name in the root namespace."""
        return self.name if self.name.startswith('/') else '/' + self.name


_LEGS_STATE = 'hexabio_msgs/msg/LegStates'
_POSE, _TWIST = 'geometry_msgs/msg/PoseStamped', 'geometry_msgs/msg/TwistStamped'
_WRENCH = 'geometry_msgs/msg/WrenchStamped'
STREAMS = {
    'legs_state': Stream('hexabio/legs/state', _LEGS_STATE, '', 1000.0, True),
    'legs_command': Stream('hexabio/legs/command', 'hexabio_msgs/msg/LegCommands', '',
                           1000.0, True),
    'load_cell_wrench': Stream('hexabio/load_cell/wrench', _WRENCH, 'load_cell', 1000.0, True),
    'platform_pose': Stream('hexabio/platform/pose', _POSE, 'base', 1000.0, True),
    'platform_twist': Stream('hexabio/platform/twist', _TWIST, 'base', 1000.0, True),
    'specimen_pose': Stream('hexabio/specimen/pose', _POSE, 'base', 1000.0, True),
    'specimen_wrench': Stream('hexabio/specimen/wrench', _WRENCH, 'specimen_cor', 1000.0,
                              True),
    'setpoint_pose': Stream('hexabio/setpoint/pose', _POSE, 'base', 1000.0, True),
    'setpoint_twist': Stream('hexabio/setpoint/twist', _TWIST, 'base', 1000.0),
    'sim_specimen_pose_true': Stream('hexabio/sim/specimen_pose_true', _POSE, 'base', 1000.0,
                                     True),
    'sim_specimen_wrench_true': Stream('hexabio/sim/specimen_wrench_true', _WRENCH,
                                       'specimen_cor', 1000.0, True),
    'load_control_status': Stream('hexabio/load_control/status',
                                  'hexabio_msgs/msg/LoadControlStatus', 'specimen_cor',
                                  250.0, True),
    'preload_solution': Stream('hexabio/preload/solution', 'hexabio_msgs/msg/PreloadSolution',
                               'base', 250.0),
    'diagnostics': Stream('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', '', 1.0),
    'trial_events': Stream('hexabio/trial/events', 'hexabio_msgs/msg/TrialEvent', '', None,
                           True),
    'faults': Stream('hexabio/faults', 'hexabio_msgs/msg/Fault', '', None, True),
    'sim_run_until': Stream('hexabio/sim/run_until', 'std_msgs/msg/Int64'),
    'recorder_progress': Stream('hexabio/recorder/progress', 'std_msgs/msg/Int64'),
    'recorder_status': Stream('hexabio/recorder/status', 'std_msgs/msg/String'),
    'rig_markers': Stream('hexabio/rig/markers', 'visualization_msgs/msg/MarkerArray', '',
                          20.0),
    'clock': Stream('clock', 'rosgraph_msgs/msg/Clock'),
}

# relative names, and the names in the root namespace (a node started without a namespace;
# bags, reports), by key
NAMES = {key: s.name for key, s in STREAMS.items()}
TOPICS = {key: s.topic for key, s in STREAMS.items()}
# what a trial's bag holds: topic -> type
RECORDED = {s.topic: s.type for s in STREAMS.values() if s.recorded}
