"""ROS 2 message definitions (``ros2msg`` text of the Jazzy message packages) for MCAP schemas, without ROS.

:func:`schema_text` gives a type's concatenated definition in the form rosbag2 writes to MCAP; the tests compare
the field lines with the ``.msg`` files of the installed message wheels.
"""

from __future__ import annotations

from perception.errors import PerceptionError


class DefinitionError(PerceptionError):
    """No definition is held for a message type."""


# Field lines of the Jazzy message definitions (comments and blank lines removed; constants kept).
_DEFS = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/msg/Duration": "int32 sec\nuint32 nanosec",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/msg/String": "string data",
    "std_msgs/msg/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    "rosgraph_msgs/msg/Clock": "builtin_interfaces/Time clock",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/msg/PoseArray": "std_msgs/Header header\nPose[] poses",
    "geometry_msgs/msg/PoseWithCovariance": "Pose pose\nfloat64[36] covariance",
    "geometry_msgs/msg/Twist": "Vector3 linear\nVector3 angular",
    "geometry_msgs/msg/TwistWithCovariance": "Twist twist\nfloat64[36] covariance",
    "geometry_msgs/msg/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/msg/TransformStamped": "std_msgs/Header header\nstring child_frame_id\nTransform transform",
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "sensor_msgs/msg/Image": "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
    "uint8 is_bigendian\nuint32 step\nuint8[] data",
    "sensor_msgs/msg/RegionOfInterest": "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\n"
    "bool do_rectify",
    "sensor_msgs/msg/CameraInfo": "std_msgs/Header header\nuint32 height\nuint32 width\n"
    "string distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
    "uint32 binning_y\nRegionOfInterest roi",
    "sensor_msgs/msg/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "sensor_msgs/msg/LaserScan": "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\n"
    "float32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\n"
    "float32 range_max\nfloat32[] ranges\nfloat32[] intensities",
    "nav_msgs/msg/Odometry": "std_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist",
    "nav_msgs/msg/MapMetaData": "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n"
    "uint32 height\ngeometry_msgs/Pose origin",
    "nav_msgs/msg/OccupancyGrid": "std_msgs/Header header\nMapMetaData info\nint8[] data",
    "visualization_msgs/msg/UVCoordinate": "float32 u\nfloat32 v",
    "visualization_msgs/msg/MeshFile": "string filename\nuint8[] data",
    "visualization_msgs/msg/Marker": "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\n"
    "int32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
    "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\n"
    "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\n"
    "int32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\n"
    "std_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n"
    "geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n"
    "sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\n"
    "string mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials",
    "visualization_msgs/msg/MarkerArray": "Marker[] markers",
    "visualization_msgs/msg/ImageMarker": "int32 CIRCLE=0\nint32 LINE_STRIP=1\nint32 LINE_LIST=2\n"
    "int32 POLYGON=3\nint32 POINTS=4\nint32 ADD=0\nint32 REMOVE=1\nstd_msgs/Header header\nstring ns\n"
    "int32 id\nint32 type\nint32 action\ngeometry_msgs/Point position\nfloat32 scale\n"
    "std_msgs/ColorRGBA outline_color\nuint8 filled\nstd_msgs/ColorRGBA fill_color\n"
    "builtin_interfaces/Duration lifetime\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] outline_colors",
}
_PRIMITIVES = {
    "bool",
    "byte",
    "char",
    "float32",
    "float64",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
    "string",
    "wstring",
}


def _dependencies(name: str) -> list[str]:
    """Full names of the message types used by ``name``'s fields, depth first, each once."""
    out: list[str] = []

    def visit(n: str) -> None:
        for line in _DEFS[n].splitlines():
            base = line.split()[0].split("[")[0].split("<")[0]
            if base in _PRIMITIVES:
                continue
            p, _, t = base.rpartition("/")
            full = f"{p or n.split('/')[0]}/msg/{t}"
            if full not in out:
                out.append(full)
                visit(full)

    if name not in _DEFS:
        raise DefinitionError(f"no message definition for {name!r}; known: {', '.join(sorted(_DEFS))}")
    visit(name)
    return out


def schema_text(name: str) -> str:
    """The concatenated ROS 2 definition of message type ``name`` (e.g. ``sensor_msgs/msg/Image``), in the form
    rosbag2 writes to MCAP: the type's fields, then each dependency after a ``MSG: pkg/Type`` separator."""
    deps = _dependencies(name)
    parts = [_DEFS[name]]
    for dep in deps:
        pkg, _, typ = dep.split("/")
        parts.append("=" * 80 + f"\nMSG: {pkg}/{typ}\n" + _DEFS[dep])
    return "\n".join(parts) + "\n"


def message_types() -> list[str]:
    """Every message type this module can write."""
    return sorted(_DEFS)
