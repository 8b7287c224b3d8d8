"""tf2_msgs, built in ros_ws from ros2/geometry2 jazzy's interface files: its type hashes are
upstream Jazzy's (so a full ROS 2 Jazzy install on another machine reads our /tf), it is the
only tf2_msgs on the path, and it imports."""

import json

import pytest
from rosbags.typesys import get_typestore, Stores

from helpers.processes import REPO, run_python

SHARE = REPO / 'ros_ws/install/tf2_msgs/share/tf2_msgs'

# The RIHS01 hashes rosidl published for upstream tf2_msgs. Source: the rosidl_generator_c
# headers generated from ros2/geometry2's tf2_msgs, as micro-ROS ships them
# (github.com/micro-ROS/micro_ros_arduino, commit 57e9c210191a909ab7fddaa2b80f10d40ff3ebb7,
# src/tf2_msgs/msg/detail/tf_message__struct.h, tf2_error__struct.h,
# srv/detail/frame_graph__struct.h, action/detail/lookup_transform__struct.h: the
# *__TYPE_HASH byte arrays). tf2_msgs' interface files are the same on jazzy and rolling, and
# the TFMessage value is the one a Jazzy rosbag2 writes as the /tf topic's
# type_description_hash in metadata.yaml (ros_distro: jazzy).
UPSTREAM_JAZZY_HASHES = {
    'msg/TFMessage': 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087',
    'msg/TF2Error': 'RIHS01_db2485e7d6a0ec75bf087e058ee45df682acc3a621ca7780503d10aac141809a',
    'srv/FrameGraph': 'RIHS01_0d1fbc6222c018ba5f33822904a2fdd4063705289956d3fdde07cd8c50fe8067',
    'action/LookupTransform':
        'RIHS01_0b8adf6bc0b5958879e3265b41a457e03558fe523890a81252c70eba97a82c5d',
}


def built_hash(interface):
    """The RIHS01 hash rosidl generated here for tf2_msgs/<interface>."""
    description = json.loads((SHARE / f'{interface}.json').read_text())
    hashes = {h['type_name']: h['hash_string'] for h in description['type_hashes']}
    return hashes[f'tf2_msgs/{interface}']


@pytest.mark.parametrize('interface', sorted(UPSTREAM_JAZZY_HASHES))
def test_type_hash_equals_upstream_jazzy(install_dir, interface):
    assert built_hash(interface) == UPSTREAM_JAZZY_HASHES[interface]


@pytest.mark.parametrize('interface', ['msg/TFMessage', 'msg/TF2Error'])
def test_type_hash_equals_rosbags_jazzy_typestore(install_dir, interface):
    # rosbags computes RIHS01 itself from its own copy of the Jazzy message definitions
    typestore = get_typestore(Stores.ROS2_JAZZY)
    assert built_hash(interface) == typestore.hash_rihs01(f'tf2_msgs/{interface}')


def test_publisher_advertises_upstream_hash_and_venv_has_no_other_tf2_msgs(install_dir):
    # what discovery tells a remote ROS install: the hash of a real /tf publisher's type
    result = run_python('''
import importlib.metadata, importlib.util, os, sys
import rclpy
from tf2_msgs.msg import TFMessage
print(importlib.util.find_spec('tf2_msgs').origin)
print(sorted(str(d.locate_file('')) for d in importlib.metadata.distributions()
             if 'tf2' in (d.metadata['Name'] or '').lower()))
print(sorted(p for p in sys.path if os.path.isdir(os.path.join(p, 'tf2_msgs'))))
rclpy.init()
node = rclpy.create_node('test_tf2_msgs')
node.create_publisher(TFMessage, '/tf', 1)
print(node.get_publishers_info_by_topic('/tf')[0].topic_type_hash)
''')
    assert result.returncode == 0, result.stderr
    origin, distributions, paths, advertised = result.stdout.split('\n')[:4]
    assert origin == str(REPO / 'ros_ws/install/tf2_msgs/lib/python3.11/site-packages'
                                '/tf2_msgs/__init__.py')
    site_packages = str(REPO / 'ros_ws/install/tf2_msgs/lib/python3.11/site-packages')
    # ours alone: no PyPI wheel of tf2_msgs (nor of tf2_ros) in the venv
    assert distributions == str([site_packages])
    assert paths == str([site_packages])
    assert advertised == UPSTREAM_JAZZY_HASHES['msg/TFMessage']


def test_interface_files_are_upstream_verbatim(install_dir):
    # the hash covers field names and types only; the definitions must also read the same
    assert (SHARE / 'msg/TFMessage.msg').read_text() == (
        'geometry_msgs/TransformStamped[] transforms\n')
    tf2_error = (SHARE / 'msg/TF2Error.msg').read_text().splitlines()
    assert tf2_error[:7] == [f'uint8 {name} = {i}' for i, name in enumerate(
        ['NO_ERROR', 'LOOKUP_ERROR', 'CONNECTIVITY_ERROR', 'EXTRAPOLATION_ERROR',
         'INVALID_ARGUMENT_ERROR', 'TIMEOUT_ERROR', 'TRANSFORM_ERROR'])]
    assert tf2_error[-2:] == ['uint8 error', 'string error_string']
