"""ROS 2 messages as DDS sees them: IDL types and names for talking to ROS 2 without ROS.

A ROS 2 node on Fast DDS or Cyclone DDS puts the topic ``/camera/image_raw`` on the DDS
topic ``rt/camera/image_raw`` with the type ``sensor_msgs::msg::dds_::Image_``, encoded
as plain CDR (XCDR1, final structs, fields in message-definition order). The dataclasses
here are those types for the ``cyclonedds`` Python package; their field names, order and
types are the ROS 2 definitions, checked against ``rosbags``' type store in
``tests/test_ros2_types.py``, so what they put on the wire is byte for byte what rclpy
would (and what rosbag2 records).

``uint8[] data`` is declared as ``sequence<uint8>`` (what the type information says),
but is carried as ``bytes`` (the same wire bytes): the generic sequence code would make
a list of a million Python ints per camera frame.

Importing this module imports ``cyclonedds``; only the DDS transport does.
"""

# no `from __future__ import annotations`: cyclonedds reads these annotations at runtime

from dataclasses import dataclass

from cyclonedds.idl import IdlStruct
from cyclonedds.idl._machinery import BytesMachine, PlainCdrV2SequenceOfPrimitiveMachine
from cyclonedds.idl.types import (
    array,
    float32,
    float64,
    int8,
    int32,
    sequence,
    uint8,
    uint16,
    uint32,
)

ROS_TOPIC_PREFIX = "rt"


def dds_topic(ros_topic: str) -> str:
    """The DDS topic of a fully qualified ROS 2 topic: ``/a/b`` → ``rt/a/b``."""
    assert ros_topic.startswith("/"), ros_topic
    return ROS_TOPIC_PREFIX + ros_topic


def dds_type_name(ros_type: str) -> str:
    """``sensor_msgs/msg/Image`` → ``sensor_msgs::msg::dds_::Image_`` (rosidl's DDS name)."""
    package, kind, name = ros_type.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def ros_type_name(dds_type: str) -> str | None:
    """The inverse of ``dds_type_name``; None for a type that is not a ROS 2 message."""
    parts = dds_type.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        return None
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces.msg.dds_.Time_"):
    """``builtin_interfaces/msg/Time``."""

    sec: int32
    nanosec: uint32


@dataclass
class Header_(IdlStruct, typename="std_msgs.msg.dds_.Header_"):
    """``std_msgs/msg/Header``."""

    stamp: Time_
    frame_id: str


@dataclass
class Image_(IdlStruct, typename="sensor_msgs.msg.dds_.Image_"):
    """``sensor_msgs/msg/Image``."""

    header: Header_
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class CompressedImage_(IdlStruct, typename="sensor_msgs.msg.dds_.CompressedImage_"):
    """``sensor_msgs/msg/CompressedImage``."""

    header: Header_
    format: str
    data: sequence[uint8]


@dataclass
class Float32_(IdlStruct, typename="std_msgs.msg.dds_.Float32_"):
    """``std_msgs/msg/Float32``."""

    data: float32


@dataclass
class String_(IdlStruct, typename="std_msgs.msg.dds_.String_"):
    """``std_msgs/msg/String``."""

    data: str


@dataclass
class NavSatStatus_(IdlStruct, typename="sensor_msgs.msg.dds_.NavSatStatus_"):
    """``sensor_msgs/msg/NavSatStatus`` (``status`` -1: no fix; 0 to 2: a fix)."""

    status: int8
    service: uint16


@dataclass
class NavSatFix_(IdlStruct, typename="sensor_msgs.msg.dds_.NavSatFix_"):
    """``sensor_msgs/msg/NavSatFix``."""

    header: Header_
    status: NavSatStatus_
    latitude: float64
    longitude: float64
    altitude: float64
    position_covariance: array[float64, 9]
    position_covariance_type: uint8


@dataclass
class RegionOfInterest_(IdlStruct, typename="sensor_msgs.msg.dds_.RegionOfInterest_"):
    """``sensor_msgs/msg/RegionOfInterest``."""

    x_offset: uint32
    y_offset: uint32
    height: uint32
    width: uint32
    do_rectify: bool


@dataclass
class CameraInfo_(IdlStruct, typename="sensor_msgs.msg.dds_.CameraInfo_"):
    """``sensor_msgs/msg/CameraInfo``."""

    header: Header_
    height: uint32
    width: uint32
    distortion_model: str
    d: sequence[float64]
    k: array[float64, 9]
    r: array[float64, 9]
    p: array[float64, 12]
    binning_x: uint32
    binning_y: uint32
    roi: RegionOfInterest_


@dataclass
class Vector3_(IdlStruct, typename="geometry_msgs.msg.dds_.Vector3_"):
    """``geometry_msgs/msg/Vector3``."""

    x: float64
    y: float64
    z: float64


@dataclass
class Point_(IdlStruct, typename="geometry_msgs.msg.dds_.Point_"):
    """``geometry_msgs/msg/Point``."""

    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion_(IdlStruct, typename="geometry_msgs.msg.dds_.Quaternion_"):
    """``geometry_msgs/msg/Quaternion``."""

    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Imu_(IdlStruct, typename="sensor_msgs.msg.dds_.Imu_"):
    """``sensor_msgs/msg/Imu``."""

    header: Header_
    orientation: Quaternion_
    orientation_covariance: array[float64, 9]
    angular_velocity: Vector3_
    angular_velocity_covariance: array[float64, 9]
    linear_acceleration: Vector3_
    linear_acceleration_covariance: array[float64, 9]


@dataclass
class Pose_(IdlStruct, typename="geometry_msgs.msg.dds_.Pose_"):
    """``geometry_msgs/msg/Pose``."""

    position: Point_
    orientation: Quaternion_


@dataclass
class PoseWithCovariance_(IdlStruct, typename="geometry_msgs.msg.dds_.PoseWithCovariance_"):
    """``geometry_msgs/msg/PoseWithCovariance``."""

    pose: Pose_
    covariance: array[float64, 36]


@dataclass
class Twist_(IdlStruct, typename="geometry_msgs.msg.dds_.Twist_"):
    """``geometry_msgs/msg/Twist``."""

    linear: Vector3_
    angular: Vector3_


@dataclass
class TwistWithCovariance_(IdlStruct, typename="geometry_msgs.msg.dds_.TwistWithCovariance_"):
    """``geometry_msgs/msg/TwistWithCovariance``."""

    twist: Twist_
    covariance: array[float64, 36]


@dataclass
class Odometry_(IdlStruct, typename="nav_msgs.msg.dds_.Odometry_"):
    """``nav_msgs/msg/Odometry``."""

    header: Header_
    child_frame_id: str
    pose: PoseWithCovariance_
    twist: TwistWithCovariance_


def _octets(cls: type, field: str = "data") -> None:
    """Carry ``sequence<uint8>`` ``field`` as ``bytes``: the same bytes on the wire."""
    idl = cls.__idl__  # type: ignore[attr-defined]
    idl.populate()
    for machine in (idl.v1_machine, idl.v2_machine):
        assert isinstance(machine.members_machines[field], PlainCdrV2SequenceOfPrimitiveMachine)
        machine.members_machines[field] = BytesMachine()


_octets(Image_)
_octets(CompressedImage_)

MESSAGE_TYPES: dict[str, type[IdlStruct]] = {
    "builtin_interfaces/msg/Time": Time_,
    "std_msgs/msg/Header": Header_,
    "sensor_msgs/msg/Image": Image_,
    "sensor_msgs/msg/CompressedImage": CompressedImage_,
    "std_msgs/msg/Float32": Float32_,
    "std_msgs/msg/String": String_,
    "sensor_msgs/msg/NavSatStatus": NavSatStatus_,
    "sensor_msgs/msg/NavSatFix": NavSatFix_,
    "sensor_msgs/msg/RegionOfInterest": RegionOfInterest_,
    "sensor_msgs/msg/CameraInfo": CameraInfo_,
    "geometry_msgs/msg/Vector3": Vector3_,
    "geometry_msgs/msg/Point": Point_,
    "geometry_msgs/msg/Quaternion": Quaternion_,
    "sensor_msgs/msg/Imu": Imu_,
    "geometry_msgs/msg/Pose": Pose_,
    "geometry_msgs/msg/PoseWithCovariance": PoseWithCovariance_,
    "geometry_msgs/msg/Twist": Twist_,
    "geometry_msgs/msg/TwistWithCovariance": TwistWithCovariance_,
    "nav_msgs/msg/Odometry": Odometry_,
}


def header(t: float, frame_id: str = "") -> Header_:
    """A header stamped ``t`` seconds (since the epoch, or any clock the caller keeps)."""
    ns = int(round(t * 1e9))
    return Header_(Time_(ns // 1_000_000_000, ns % 1_000_000_000), frame_id)
