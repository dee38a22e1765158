"""What a run log holds: message types and their definitions, the matrix layouts, QoS.

A run is a rosbag2 directory (``metadata.yaml`` format version 9, the one ROS 2
Jazzy's rosbag2 writes) holding one MCAP file of CDR-serialised ROS 2 messages.
Nothing here imports ROS: the ``.msg`` definitions of the few message types a run
uses are embedded, with their RIHS01 type hashes, so that ``ros2 bag``, rosbags,
the mcap readers and Foxglove all decode the logs.

Layout of a matrix ``M`` (``rows x cols``) in a ``std_msgs/msg/Float64MultiArray``:
``layout.dim[0] = (label0, rows, rows * cols)``, ``layout.dim[1] = (label1, cols, cols)``,
``data_offset = 0``, data row-major. States use the labels ``('samples', 'states')``,
inputs ``('samples', 'inputs')``, the plants' parameter draws ``('samples',
'parameters')`` and gains ``('rows', 'cols')``. Readers check the layout and reject
one that does not match.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from pc_robust_ros.core.errors import ArgumentError

__all__ = [
    'FLOAT64', 'FLOAT64_MULTIARRAY', 'STRING', 'GAIN_LABELS', 'INPUT_LABELS', 'SAMPLE_LABELS',
    'STATE_LABELS', 'MESSAGE_TYPES', 'METADATA_FILE', 'QOS_PRESETS',
    'ROSBAG2_METADATA_VERSION', 'ROS_DISTRO', 'MessageType', 'QosProfile', 'qos_yaml',
]

FLOAT64_MULTIARRAY = 'std_msgs/msg/Float64MultiArray'
FLOAT64 = 'std_msgs/msg/Float64'
STRING = 'std_msgs/msg/String'

#: Float64MultiArray labels of the sample plants' states, inputs, a gain, and the draws Δ.
STATE_LABELS = ('samples', 'states')
INPUT_LABELS = ('samples', 'inputs')
GAIN_LABELS = ('rows', 'cols')
SAMPLE_LABELS = ('samples', 'parameters')

#: The rosbag2 metadata format of ROS 2 Jazzy (rosbag2 0.26): QoS profiles as YAML
#: lists with policy names, not numbers.
ROSBAG2_METADATA_VERSION = 9
METADATA_FILE = 'metadata.yaml'
#: The MCAP metadata record ``pc-robust reindex`` leaves in a run it rebuilt.
REINDEX_RECORD = 'pc_robust_ros.reindex'
ROS_DISTRO = 'jazzy'


# -- message definitions ------------------------------------------------------------
# The .msg texts of the installed interfaces (ros-jazzy-std-msgs 5.3.6), so that a run
# can be written and read with no ROS install.

_FLOAT64_MULTIARRAY_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# Please look at the MultiArrayLayout message definition for
# documentation on all multiarrays.

MultiArrayLayout  layout        # specification of data layout
float64[]         data          # array of data
'''

_MULTIARRAY_LAYOUT_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# The multiarray declares a generic multi-dimensional array of a
# particular data type.  Dimensions are ordered from outer most
# to inner most.
#
# Accessors should ALWAYS be written in terms of dimension stride
# and specified outer-most dimension first.
#
# multiarray(i,j,k) = data[data_offset + dim_stride[1]*i + dim_stride[2]*j + k]
#
# A standard, 3-channel 640x480 image with interleaved color channels
# would be specified as:
#
# dim[0].label  = "height"
# dim[0].size   = 480
# dim[0].stride = 3*640*480 = 921600  (note dim[0] stride is just size of image)
# dim[1].label  = "width"
# dim[1].size   = 640
# dim[1].stride = 3*640 = 1920
# dim[2].label  = "channel"
# dim[2].size   = 3
# dim[2].stride = 3
#
# multiarray(i,j,k) refers to the ith row, jth column, and kth channel.

MultiArrayDimension[] dim # Array of dimension properties
uint32 data_offset        # padding bytes at front of data
'''

_MULTIARRAY_DIMENSION_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string label   # label of given dimension
uint32 size    # size of given dimension (in type units)
uint32 stride  # stride of given dimension
'''

_FLOAT64_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

float64 data
'''

_STRING_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
'''

_SEPARATOR = '=' * 80


def _concatenate(root: str, deps: Sequence[tuple[str, str]]) -> str:
    # The concatenated form rosbag2 and mcap_ros2 use: each dependency after a line of
    # 80 '=' and a 'MSG: pkg/Type' line.
    parts = [root]
    for name, text in deps:
        parts.append(f'\n{_SEPARATOR}\nMSG: {name}\n{text}')
    return ''.join(parts)


@dataclass(frozen=True)
class MessageType:
    """A ROS 2 message type a run log can hold.

    Attributes
    ----------
    name
        The full type name, e.g. ``std_msgs/msg/Float64MultiArray``.
    definition
        The concatenated ``ros2msg`` definition (the MCAP schema data).
    type_hash
        The RIHS01 type description hash of ROS 2 Jazzy's interface.
    """

    name: str
    definition: str
    type_hash: str


#: The message types a :class:`RunWriter` can register, by full name.
MESSAGE_TYPES: dict[str, MessageType] = {
    t.name: t for t in (
        MessageType(FLOAT64_MULTIARRAY, _concatenate(_FLOAT64_MULTIARRAY_MSG, [
            ('std_msgs/MultiArrayLayout', _MULTIARRAY_LAYOUT_MSG),
            ('std_msgs/MultiArrayDimension', _MULTIARRAY_DIMENSION_MSG)]),
            'RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f'),
        MessageType(FLOAT64, _FLOAT64_MSG,
                    'RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a'),
        MessageType(STRING, _STRING_MSG,
                    'RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18'),
    )
}


# -- QoS ------------------------------------------------------------------------------

# RMW_DURATION_INFINITE, as rosbag2 records a publisher's unset deadline and lifespan.
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}


@dataclass(frozen=True)
class QosProfile:
    """The QoS a topic was offered with, as rosbag2 stores it for replay.

    ``ros2 bag play`` re-offers the recorded reliability and durability, so a
    ``transient_local`` topic (a latched gain) reaches late subscribers on replay too.

    Attributes
    ----------
    reliability
        ``'reliable'`` or ``'best_effort'``.
    durability
        ``'volatile'`` or ``'transient_local'``.
    depth
        The history depth (keep-last), >= 1.
    """

    reliability: str = 'reliable'
    durability: str = 'volatile'
    depth: int = 10

    def __post_init__(self) -> None:
        if self.reliability not in ('reliable', 'best_effort'):
            raise ArgumentError(f"qos reliability must be 'reliable' or 'best_effort', "
                                f'got {self.reliability!r}')
        if self.durability not in ('volatile', 'transient_local'):
            raise ArgumentError(f"qos durability must be 'volatile' or 'transient_local', "
                                f'got {self.durability!r}')
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 1:
            raise ArgumentError(f'qos depth must be an integer >= 1, got {self.depth!r}')

    def to_rosbag2(self) -> dict[str, Any]:
        """Return the profile as one entry of rosbag2's ``offered_qos_profiles`` (v9)."""
        return {
            'history': 'keep_last',
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': dict(_INFINITE),
            'lifespan': dict(_INFINITE),
            'liveliness': 'automatic',
            'liveliness_lease_duration': dict(_INFINITE),
            'avoid_ros_namespace_conventions': False,
        }


#: Named profiles: ``latched`` (reliable, transient_local, depth 1) for gains and
#: reports, ``reliable`` (volatile, depth 10) and ``sensor_data`` (best effort, depth 5)
#: for high-rate streams.
QOS_PRESETS: dict[str, QosProfile] = {
    'latched': QosProfile('reliable', 'transient_local', 1),
    'reliable': QosProfile('reliable', 'volatile', 10),
    'sensor_data': QosProfile('best_effort', 'volatile', 5),
}


def qos_yaml(profile: QosProfile) -> str:
    """Return a channel's ``offered_qos_profiles`` metadata: the rosbag2 list, as YAML."""
    return yaml.safe_dump([profile.to_rosbag2()], sort_keys=False, default_flow_style=False)
