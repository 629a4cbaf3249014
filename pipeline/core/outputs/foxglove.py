"""Writing ROS 2 MCAP files for Foxglove: message definitions, a writer, a layout.

- Message definitions are ros2msg text (the concatenated form ``ros2 bag`` records, with
  ``MSG:`` sections for dependencies), so the ``mcap_ros2`` decoder and Foxglove read every
  message without any schema package installed. ``foxglove_msgs`` types (LocationFix,
  SceneUpdate and its primitives, GeoJSON) follow the ROS 2 definitions of
  foxglove/schemas ``ros_foxglove_msgs/ros2/*.msg`` (foxglove_msgs 2.x/3.x field lists,
  comments left out; LocationFix without the newer optional ``color`` field); standard types
  (tf2_msgs/TFMessage, geometry_msgs/PoseStamped) follow ROS 2 Humble.
- ``Ros2McapWriter``: the ``mcap`` writer with the ``ros2`` profile, messages serialised by
  ``mcap_ros2``'s CDR encoder, and ``offered_qos_profiles`` channel metadata as rosbag2
  writes it (so ``ros2 bag play`` publishes with the recorded QoS rather than defaults).
"""

from __future__ import annotations

from typing import Any, BinaryIO

import numpy as np

from pipeline.core.inputs.radar_mcap import POINTCLOUD2, POINTCLOUD2_MSGDEF

SEP = "=" * 80 + "\n"

_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_DURATION = "MSG: builtin_interfaces/Duration\nint32 sec\nuint32 nanosec\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
_VECTOR3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_POSE = (
    "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
)
_COLOR = "MSG: foxglove_msgs/Color\nfloat64 r\nfloat64 g\nfloat64 b\nfloat64 a\n"


def _msgdef(main: str, *deps: str) -> str:
    return main + "".join(SEP + d for d in deps)


TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_MESSAGE_MSGDEF = _msgdef(
    "geometry_msgs/TransformStamped[] transforms\n",
    "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/Transform transform\n",
    _HEADER,
    _TIME,
    "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\n"
    "geometry_msgs/Quaternion rotation\n",
    _VECTOR3,
    _QUAT,
)

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_STAMPED_MSGDEF = _msgdef(
    "std_msgs/Header header\ngeometry_msgs/Pose pose\n", _HEADER, _TIME, _POSE, _POINT, _QUAT
)

LOCATION_FIX = "foxglove_msgs/msg/LocationFix"
LOCATION_FIX_MSGDEF = _msgdef(
    "builtin_interfaces/Time timestamp\nstring frame_id\nfloat64 latitude\nfloat64 longitude\n"
    "float64 altitude\nfloat64[9] position_covariance\nuint8 UNKNOWN=0\nuint8 APPROXIMATED=1\n"
    "uint8 DIAGONAL_KNOWN=2\nuint8 KNOWN=3\nuint8 position_covariance_type\n",
    _TIME,
)

GEOJSON = "foxglove_msgs/msg/GeoJSON"
GEOJSON_MSGDEF = "string geojson\n"

SCENE_UPDATE = "foxglove_msgs/msg/SceneUpdate"
SCENE_UPDATE_MSGDEF = _msgdef(
    "foxglove_msgs/SceneEntityDeletion[] deletions\nfoxglove_msgs/SceneEntity[] entities\n",
    "MSG: foxglove_msgs/SceneEntityDeletion\nbuiltin_interfaces/Time timestamp\n"
    "uint8 MATCHING_ID=0\nuint8 ALL=1\nuint8 type\nstring id\n",
    _TIME,
    "MSG: foxglove_msgs/SceneEntity\nbuiltin_interfaces/Time timestamp\nstring frame_id\n"
    "string id\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n"
    "foxglove_msgs/KeyValuePair[] metadata\nfoxglove_msgs/ArrowPrimitive[] arrows\n"
    "foxglove_msgs/CubePrimitive[] cubes\nfoxglove_msgs/SpherePrimitive[] spheres\n"
    "foxglove_msgs/CylinderPrimitive[] cylinders\nfoxglove_msgs/LinePrimitive[] lines\n"
    "foxglove_msgs/TriangleListPrimitive[] triangles\nfoxglove_msgs/TextPrimitive[] texts\n"
    "foxglove_msgs/ModelPrimitive[] models\n",
    _DURATION,
    "MSG: foxglove_msgs/KeyValuePair\nstring key\nstring value\n",
    "MSG: foxglove_msgs/ArrowPrimitive\ngeometry_msgs/Pose pose\nfloat64 shaft_length\n"
    "float64 shaft_diameter\nfloat64 head_length\nfloat64 head_diameter\n"
    "foxglove_msgs/Color color\n",
    _POSE,
    _POINT,
    _QUAT,
    _COLOR,
    "MSG: foxglove_msgs/CubePrimitive\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\n"
    "foxglove_msgs/Color color\n",
    _VECTOR3,
    "MSG: foxglove_msgs/SpherePrimitive\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\n"
    "foxglove_msgs/Color color\n",
    "MSG: foxglove_msgs/CylinderPrimitive\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\n"
    "float64 bottom_scale\nfloat64 top_scale\nfoxglove_msgs/Color color\n",
    "MSG: foxglove_msgs/LinePrimitive\nuint8 LINE_STRIP=0\nuint8 LINE_LOOP=1\nuint8 LINE_LIST=2\n"
    "uint8 type\ngeometry_msgs/Pose pose\nfloat64 thickness\nbool scale_invariant\n"
    "geometry_msgs/Point[] points\nfoxglove_msgs/Color color\nfoxglove_msgs/Color[] colors\n"
    "uint32[] indices\n",
    "MSG: foxglove_msgs/TriangleListPrimitive\ngeometry_msgs/Pose pose\n"
    "geometry_msgs/Point[] points\nfoxglove_msgs/Color color\nfoxglove_msgs/Color[] colors\n"
    "uint32[] indices\n",
    "MSG: foxglove_msgs/TextPrimitive\ngeometry_msgs/Pose pose\nbool billboard\n"
    "float64 font_size\nbool scale_invariant\nfoxglove_msgs/Color color\nstring text\n",
    "MSG: foxglove_msgs/ModelPrimitive\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\n"
    "foxglove_msgs/Color color\nbool override_color\nstring url\nstring media_type\n"
    "uint8[] data\n",
)

MSGDEFS: dict[str, str] = {
    POINTCLOUD2: POINTCLOUD2_MSGDEF,
    TF_MESSAGE: TF_MESSAGE_MSGDEF,
    POSE_STAMPED: POSE_STAMPED_MSGDEF,
    LOCATION_FIX: LOCATION_FIX_MSGDEF,
    GEOJSON: GEOJSON_MSGDEF,
    SCENE_UPDATE: SCENE_UPDATE_MSGDEF,
}

# rosbag2's offered_qos_profiles (Humble's integer spelling): reliable, volatile, keep last;
# /tf_static transient-local with depth 1 as tf2's static broadcaster offers it.
_INFINITE = "    sec: 2147483647\n    nsec: 4294967295\n"


def qos_profiles(durability: str = "volatile", depth: int = 10) -> str:
    dur = {"transient_local": 1, "volatile": 2}[durability]
    return (
        f"- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {dur}\n"
        f"  deadline:\n{_INFINITE}  lifespan:\n{_INFINITE}  liveliness: 1\n"
        f"  liveliness_lease_duration:\n{_INFINITE}  avoid_ros_namespace_conventions: false"
    )


def stamp(t_ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nanosec": nsec}


def quaternion(rot: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) as (x, y, z, w), w >= 0."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(rot, np.float64)
    q = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat()
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return q.reshape(*r.shape[:-2], 4)


def pose(position, q) -> dict:
    return {
        "position": {"x": float(position[0]), "y": float(position[1]), "z": float(position[2])},
        "orientation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])},
    }


def colour(rgb: tuple[int, int, int], a: float = 1.0) -> dict[str, float]:
    return {"r": rgb[0] / 255.0, "g": rgb[1] / 255.0, "b": rgb[2] / 255.0, "a": float(a)}


def rgb_float(rgb: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colours -> float32 whose bits are 0x00RRGGBB (PCL's packed ``rgb``)."""
    c = np.asarray(rgb, np.uint32).reshape(-1, 3)
    packed = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    return packed.astype("<u4").view("<f4")


def unpack_rgb(values: np.ndarray) -> np.ndarray:
    """The inverse of rgb_float: float32 -> (N, 3) uint8."""
    u = np.asarray(values, "<f4").view("<u4")
    return np.stack([(u >> 16) & 255, (u >> 8) & 255, u & 255], axis=1).astype(np.uint8)


class Ros2McapWriter:
    """ROS 2 MCAP writer: one schema per type, one channel per topic (with QoS metadata)."""

    def __init__(self, fh: BinaryIO, library: str):
        from mcap.writer import CompressionType, Writer

        self._w = Writer(fh, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024)
        self._w.start(profile="ros2", library=library)
        self._schemas: dict[str, int] = {}
        self._encoders: dict[str, Any] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq: dict[str, int] = {}

    def channel(
        self, topic: str, type_name: str, qos: str | None = None, msgdef: str | None = None
    ) -> None:
        """Register ``topic`` (type from MSGDEFS, or ``msgdef`` for a project type)."""
        from mcap_ros2._dynamic import serialize_dynamic

        if topic in self._channels:
            raise ValueError(f"topic {topic!r} registered twice")
        if type_name not in self._schemas:
            msgdef = msgdef or MSGDEFS[type_name]
            self._schemas[type_name] = self._w.register_schema(
                type_name, "ros2msg", msgdef.encode()
            )
            self._encoders[type_name] = serialize_dynamic(type_name, msgdef)[type_name]
        cid = self._w.register_channel(
            topic,
            "cdr",
            self._schemas[type_name],
            {"offered_qos_profiles": qos or qos_profiles()},
        )
        self._channels[topic] = (cid, type_name)
        self._seq[topic] = 0

    def write(self, topic: str, msg: dict, t_ns: int) -> None:
        cid, type_name = self._channels[topic]
        self._w.add_message(
            cid,
            log_time=int(t_ns),
            data=self._encoders[type_name](msg),
            publish_time=int(t_ns),
            sequence=self._seq[topic],
        )
        self._seq[topic] += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._w.add_metadata(name, data)

    def finish(self) -> None:
        self._w.finish()


# --------------------------------------------------------------------------------------
# Layout (Foxglove's layout JSON: configById + the mosaic tree)
# --------------------------------------------------------------------------------------


def cloud_settings(point_size: float = 4.0, decay_s: float = 1.0, visible: bool = True) -> dict:
    """3D-panel settings of a PointCloud2 topic coloured by its packed ``rgb`` field."""
    return {
        "visible": visible,
        "colorMode": "rgb",
        "colorField": "rgb",
        "pointSize": point_size,
        "pointShape": "circle",
        "decayTime": decay_s,
    }


def layout(
    three_d_topics: dict[str, dict],
    follow_frame: str,
    map_topics: list[str],
    map_center: tuple[float, float],
    plot_series: list[tuple[str, str, str]],
    camera_distance_m: float = 150.0,
    map_colours: dict[str, str] | None = None,
) -> dict:
    """A three-panel layout: 3D (left), Map over a Plot (right).

    ``plot_series``: (message path, legend, hex colour)."""
    three_d = {
        "cameraState": {
            "distance": camera_distance_m,
            "perspective": True,
            "phi": 50.0,
            "thetaOffset": 45.0,
            "targetOffset": [0, 0, 0],
            "target": [0, 0, 0],
            "targetOrientation": [0, 0, 0, 1],
            "fovy": 45,
            "near": 0.5,
            "far": 5000,
        },
        "followMode": "follow-position",
        "followTf": follow_frame,
        "scene": {"enableStats": False, "backgroundColor": "#15171c", "transforms": {}},
        "transforms": {"frame:map": {"visible": True}},
        "topics": three_d_topics,
        "layers": {
            "grid": {
                "visible": True,
                "frameId": "map",
                "size": 500,
                "divisions": 50,
                "lineWidth": 1,
                "color": "#248eff40",
                "position": [0, 0, 0],
                "rotation": [0, 0, 0],
                "layerId": "foxglove.Grid",
            }
        },
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal"},
        "imageMode": {},
    }
    map_panel = {
        "center": {"lat": float(map_center[0]), "lon": float(map_center[1])},
        "zoomLevel": 17,
        "layer": "map",
        "disabledTopics": [],
        "followTopic": "",
        "topicColors": dict(map_colours or {}),
        "topicConfig": {t: {"visible": True} for t in map_topics},
    }
    plot = {
        "title": "Returns per second by class",
        "paths": [
            {
                "value": path,
                "enabled": True,
                "timestampMethod": "receiveTime",
                "label": label,
                "color": color,
            }
            for path, label, color in plot_series
        ],
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }
    return {
        "configById": {"3D!review": three_d, "map!review": map_panel, "Plot!review": plot},
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {
            "direction": "row",
            "first": "3D!review",
            "second": {
                "direction": "column",
                "first": "map!review",
                "second": "Plot!review",
                "splitPercentage": 55,
            },
            "splitPercentage": 62,
        },
    }
