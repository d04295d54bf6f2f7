"""rrmon's DDS types are ROS 2's: names, field layouts and CDR bytes from rosbags' store.

A real ROS 2 node (Fast DDS or Cyclone DDS) matches a topic by its DDS type name and
reads the CDR by its own definition of the message, so the type names must be rosidl's
and every field must have ROS 2's name, order and type; the bytes then agree as well.
"""

from __future__ import annotations

import math
import typing

import numpy as np
import pytest
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as idl
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Nodetype

from rrmon.sources.ros2_types import (
    MESSAGE_TYPES,
    CameraInfo_,
    CompressedImage_,
    Float32_,
    Image_,
    Imu_,
    NavSatFix_,
    NavSatStatus_,
    Odometry_,
    Point_,
    Pose_,
    PoseWithCovariance_,
    Quaternion_,
    RegionOfInterest_,
    String_,
    Twist_,
    TwistWithCovariance_,
    Vector3_,
    dds_topic,
    dds_type_name,
    header,
    ros_type_name,
)

STORES = (Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY)
BASE = {
    idl.int8: "int8",
    idl.uint16: "uint16",
    idl.float64: "float64",
    bool: "bool",
    idl.int32: "int32",
    idl.uint32: "uint32",
    idl.uint8: "uint8",
    idl.float32: "float32",
    idl.float64: "float64",
    str: "string",
}


def _layout(cls: type[IdlStruct]) -> list[tuple[str, object]]:
    """(name, type) of each field, in rosbags' notation."""
    out: list[tuple[str, object]] = []
    for name, hint in typing.get_type_hints(cls, include_extras=True).items():
        if hint in BASE:
            out.append((name, (Nodetype.BASE, (BASE[hint], 0))))
        elif isinstance(hint, type) and issubclass(hint, IdlStruct):
            ros = next(k for k, v in MESSAGE_TYPES.items() if v is hint)
            out.append((name, (Nodetype.NAME, ros)))
        elif arrays := [a for a in typing.get_args(hint) if isinstance(a, idl.array)]:
            (arr,) = arrays
            out.append(
                (name, (Nodetype.ARRAY, ((Nodetype.BASE, (BASE[arr.subtype], 0)), arr.length)))
            )
        else:
            (seq,) = [a for a in typing.get_args(hint) if isinstance(a, idl.sequence)]
            assert seq.max_length is None
            out.append((name, (Nodetype.SEQUENCE, ((Nodetype.BASE, (BASE[seq.subtype], 0)), 0))))
    return out


@pytest.mark.parametrize("store", STORES, ids=lambda s: s.name)
@pytest.mark.parametrize("ros_type", sorted(MESSAGE_TYPES))
def test_field_layout_is_ros2s(store: Stores, ros_type: str) -> None:
    _consts, fields = get_typestore(store).fielddefs[ros_type]  # constants: not on the wire
    assert _layout(MESSAGE_TYPES[ros_type]) == [(n, tuple(t)) for n, t in fields]


@pytest.mark.parametrize("ros_type", sorted(MESSAGE_TYPES))
def test_dds_type_names_are_rosidls(ros_type: str) -> None:
    cls = MESSAGE_TYPES[ros_type]
    name = cls.__idl__.idl_transformed_typename  # type: ignore[attr-defined]
    assert name == dds_type_name(ros_type)
    assert ros_type_name(name) == ros_type
    package, _msg, short = ros_type.split("/")
    assert name == f"{package}::msg::dds_::{short}_"


def test_topic_and_type_names() -> None:
    assert dds_topic("/camera/image_raw") == "rt/camera/image_raw"
    assert dds_type_name("sensor_msgs/msg/Image") == "sensor_msgs::msg::dds_::Image_"
    assert ros_type_name("sensor_msgs::msg::dds_::Image_") == "sensor_msgs/msg/Image"
    assert ros_type_name("DDS::ParticipantBuiltinTopicData") is None


def _ros(store: object, t: float) -> tuple[object, object]:
    types = store.types  # type: ignore[attr-defined]
    ns = int(round(t * 1e9))
    stamp = types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return types, types["std_msgs/msg/Header"](stamp=stamp, frame_id="front_camera")


COV9 = [0.01 * k for k in range(9)]
COV36 = [0.001 * k for k in range(36)]


def _ros_imu(types: dict, hdr: object) -> object:
    v3, q = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    cov = np.array(COV9)
    return types["sensor_msgs/msg/Imu"](
        hdr, q(0.1, 0.2, 0.3, 0.9), cov, v3(0.5, -0.25, 1.5), cov, v3(0.0, 0.1, 9.81), cov
    )


def _dds_imu() -> Imu_:
    return Imu_(
        header(1717.25, "front_camera"), Quaternion_(0.1, 0.2, 0.3, 0.9), COV9,
        Vector3_(0.5, -0.25, 1.5), COV9, Vector3_(0.0, 0.1, 9.81), COV9,
    )  # fmt: skip


def _ros_odometry(types: dict, hdr: object) -> object:
    v3, q = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    pose = types["geometry_msgs/msg/Pose"](
        types["geometry_msgs/msg/Point"](1.0, 2.0, 0.5), q(0.0, 0.0, 0.0, 1.0)
    )
    twist = types["geometry_msgs/msg/Twist"](v3(0.8, 0.0, 0.0), v3(0.0, 0.0, 0.3))
    return types["nav_msgs/msg/Odometry"](
        hdr,
        "base_link",
        types["geometry_msgs/msg/PoseWithCovariance"](pose, np.array(COV36)),
        types["geometry_msgs/msg/TwistWithCovariance"](twist, np.array(COV36)),
    )


def _dds_odometry() -> Odometry_:
    pose = Pose_(Point_(1.0, 2.0, 0.5), Quaternion_(0.0, 0.0, 0.0, 1.0))
    twist = Twist_(Vector3_(0.8, 0.0, 0.0), Vector3_(0.0, 0.0, 0.3))
    return Odometry_(
        header(1717.25, "front_camera"),
        "base_link",
        PoseWithCovariance_(pose, COV36),
        TwistWithCovariance_(twist, COV36),
    )


def test_cdr_bytes_match_rosbags_both_ways() -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    types, hdr = _ros(store, 1717.25)
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 256, (5, 7 * 3 + 3), dtype=np.uint8)  # rows padded to step 24
    jpeg = rng.integers(0, 256, 101, dtype=np.uint8)
    cases = [
        (
            "sensor_msgs/msg/Image",
            types["sensor_msgs/msg/Image"](hdr, 5, 7, "bgr8", 0, 24, pixels.ravel()),
            Image_(header(1717.25, "front_camera"), 5, 7, "bgr8", 0, 24, pixels.tobytes()),
        ),
        (
            "sensor_msgs/msg/CompressedImage",
            types["sensor_msgs/msg/CompressedImage"](hdr, "jpeg", jpeg),
            CompressedImage_(header(1717.25, "front_camera"), "jpeg", jpeg.tobytes()),
        ),
        ("std_msgs/msg/Float32", types["std_msgs/msg/Float32"](14.5), Float32_(14.5)),
        (
            "sensor_msgs/msg/NavSatFix",
            types["sensor_msgs/msg/NavSatFix"](
                hdr,
                types["sensor_msgs/msg/NavSatStatus"](-1, 1),
                48.1,
                11.5,
                520.25,
                np.arange(9.0),
                2,
            ),
            NavSatFix_(
                header(1717.25, "front_camera"),
                NavSatStatus_(-1, 1),
                48.1,
                11.5,
                520.25,
                list(np.arange(9.0)),
                2,
            ),
        ),
        (
            "sensor_msgs/msg/CameraInfo",
            types["sensor_msgs/msg/CameraInfo"](
                hdr,
                360,
                640,
                "plumb_bob",
                np.array([0.1, -0.2, 0, 0, 0.05]),
                np.arange(9.0),
                np.eye(3).ravel(),
                np.arange(12.0),
                1,
                2,
                types["sensor_msgs/msg/RegionOfInterest"](1, 2, 3, 4, True),
            ),
            CameraInfo_(
                header(1717.25, "front_camera"),
                360,
                640,
                "plumb_bob",
                [0.1, -0.2, 0, 0, 0.05],
                list(np.arange(9.0)),
                list(np.eye(3).ravel()),
                list(np.arange(12.0)),
                1,
                2,
                RegionOfInterest_(1, 2, 3, 4, True),
            ),
        ),
        ("sensor_msgs/msg/Imu", _ros_imu(types, hdr), _dds_imu()),
        ("nav_msgs/msg/Odometry", _ros_odometry(types, hdr), _dds_odometry()),
        ("std_msgs/msg/String", types["std_msgs/msg/String"]("{}"), String_("{}")),
    ]
    for ros_type, theirs, ours in cases:
        wire = bytes(store.serialize_cdr(theirs, ros_type))
        assert ours.serialize(use_version_2=False) == wire, ros_type
        assert type(ours).deserialize(wire) == ours, ros_type


def test_nan_rate_survives_the_wire() -> None:
    assert math.isnan(Float32_.deserialize(Float32_(math.nan).serialize()).data)
