"""The ROS messages of one mocap frame, built the same way by the live node and the bag converter.

Topics (relative, so namespaces work):
- ``mocap/<name>/pose``   geometry_msgs/PoseStamped, one per NAMED body, only while tracked;
- ``mocap/bodies``        geometry_msgs/PoseArray of the tracked bodies (named or not), ascending id;
- ``mocap/markers``       sensor_msgs/PointCloud2, fields x, y, z (float32, m) and id (uint32, DTrack id);
- ``mocap/marker_names``  std_msgs/String, latched (transient_local), once per source: the marker
                          labels (C3D/TRC/CSV, or the node's marker_names), one per line in id order
                          (line k is the label of id k), so a consumer tells LHAND from RHAND;
- ``mocap/vehicle/odom``  nav_msgs/Odometry of the body named as the vehicle: pose in ``frame_id``,
                          twist in ``child_frame_id`` (REP-105) from filtered finite differences;
- ``/tf``                 tf2_msgs/TFMessage ``frame_id`` -> ``<frame_id>/<name>`` per tracked named
                          body, only where tf2_msgs imports (it is not among the PyPI ROS wheels).
"""

from __future__ import annotations

from collections.abc import Container, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import String

from mocap_bridge.timing import TwistFilter

try:  # feature-detect: tf2_msgs is not available everywhere (e.g. the PyPI wheels)
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the installation
    TFMessage = None
from mocap_bridge.transforms import matrix_to_quaternion

BODIES_TOPIC = 'mocap/bodies'
MARKERS_TOPIC = 'mocap/markers'
MARKER_NAMES_TOPIC = 'mocap/marker_names'
VEHICLE_TOPIC = 'mocap/vehicle/odom'
TF_TOPIC = '/tf'
TF_AVAILABLE = TFMessage is not None
_CLOUD_DTYPE = np.dtype([('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('id', '<u4')])
_CLOUD_FIELDS = [PointField(name='x', offset=0, datatype=PointField.FLOAT32, count=1),
                 PointField(name='y', offset=4, datatype=PointField.FLOAT32, count=1),
                 PointField(name='z', offset=8, datatype=PointField.FLOAT32, count=1),
                 PointField(name='id', offset=12, datatype=PointField.UINT32, count=1)]


def body_topic(name: str) -> str:
    return f'mocap/{name}/pose'


def stamp_msg(stamp_s: float) -> Time:
    ns = max(0, round(stamp_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _pose(position: list[float], quaternion: list[float], pose: Pose | None = None) -> Pose:
    """``pose`` (a new one if None) set to a position (3 floats) and quaternion (x, y, z, w)."""
    pose = Pose() if pose is None else pose
    p, o = pose.position, pose.orientation
    p.x, p.y, p.z = position
    o.x, o.y, o.z, o.w = quaternion
    return pose


def _everything(topic: str) -> bool:
    return True


def markers_cloud(frame_id: str, stamp: Time, ids: np.ndarray, positions: np.ndarray) -> PointCloud2:
    points = np.zeros(len(ids), _CLOUD_DTYPE)
    if len(ids):
        points['x'], points['y'], points['z'] = positions[:, 0], positions[:, 1], positions[:, 2]
        points['id'] = ids
    msg = PointCloud2(height=1, width=len(ids), fields=_CLOUD_FIELDS, is_bigendian=False,
                      point_step=_CLOUD_DTYPE.itemsize, row_step=_CLOUD_DTYPE.itemsize * len(ids),
                      is_dense=True)
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.data = points.tobytes()
    return msg


def cloud_points(msg: PointCloud2) -> tuple[np.ndarray, np.ndarray]:
    """(ids, positions (m, 3)) of a markers cloud built by :func:`markers_cloud`."""
    points = np.frombuffer(bytes(msg.data), _CLOUD_DTYPE)
    xyz = np.stack([points['x'], points['y'], points['z']], axis=1).astype(float)
    return points['id'].astype(np.int64), xyz


class MessageBuilder:
    """Frame data in, (topic, message) pairs out. Holds the vehicle twist filter (state across frames)."""

    def __init__(self, names: Mapping[int, str], frame_id: str = 'mocap', vehicle: str = '',
                 vehicle_child_frame: str = 'base_link', twist_cutoff_hz: float = 10.0,
                 publish_markers: bool = True, publish_tf: bool = True,
                 hybrid_names: Mapping[int, str] | None = None, marker_names: Sequence[str] = (),
                 reuse_poses: bool = False) -> None:
        """``marker_names``: the label of marker id k + 1 at index k (empty: not known).
        ``reuse_poses``: the PoseStamped and Pose objects of one frame are those of the previous one,
        overwritten (for a caller that publishes, i.e. serialises, each frame before the next; the
        node: building a Pose in rclpy costs about as much as publishing it)."""
        self.names = {int(k): v for k, v in names.items() if v}
        # 6di (inertial hybrid) bodies have ids of their own: named separately, published like bodies
        # on mocap/<name>/pose (and as the vehicle), not in mocap/bodies (whose index is the 6d id)
        self.hybrid_names = {int(k): v for k, v in (hybrid_names or {}).items() if v}
        self.publish_tf = publish_tf and TF_AVAILABLE and bool(self.names or self.hybrid_names)
        self.frame_id = frame_id
        self.vehicle = vehicle
        self.vehicle_child_frame = vehicle_child_frame
        self.publish_markers = publish_markers
        self.marker_names = [str(n) for n in marker_names] if publish_markers else []
        self.twist = TwistFilter(twist_cutoff_hz)
        self.reuse_poses = reuse_poses
        self._poses: list[Pose] = []  # the unnamed bodies' poses, by position in mocap/bodies
        self._stamped: dict[str, PoseStamped] = {}

    def _pose_slot(self, slot: int) -> Pose:
        """A Pose for the slot-th unnamed body of this frame: a new one, or the reused one."""
        if not self.reuse_poses:
            return Pose()
        while len(self._poses) <= slot:
            self._poses.append(Pose())
        return self._poses[slot]

    def _pose_stamped(self, name: str) -> PoseStamped:
        if not self.reuse_poses:
            return PoseStamped()
        msg = self._stamped.get(name)
        if msg is None:
            msg = self._stamped[name] = PoseStamped()
        return msg

    def topics(self) -> dict[str, type]:
        """Every topic this builder can produce, with its message type."""
        out: dict[str, type] = {body_topic(name): PoseStamped
                                for name in [*self.names.values(), *self.hybrid_names.values()]}
        out[BODIES_TOPIC] = PoseArray
        if self.publish_markers:
            out[MARKERS_TOPIC] = PointCloud2
        if self.marker_names:
            out[MARKER_NAMES_TOPIC] = String
        if self.vehicle:
            out[VEHICLE_TOPIC] = Odometry
        if self.publish_tf:
            out[TF_TOPIC] = TFMessage
        return out

    def build(self, stamp_s: float, body_ids: np.ndarray, tracked: np.ndarray, positions: np.ndarray,
              rotations: np.ndarray, marker_ids: np.ndarray, marker_positions: np.ndarray,
              hybrids: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
              wanted: Container[str] | None = None) -> list[tuple[str, object]]:
        """``hybrids``: (ids, tracked, positions, rotations) of the frame's 6di bodies. ``wanted``:
        the topics to build (None: all); the others are left out, and their messages never built
        (the node passes the topics that have subscribers). The vehicle twist filter is updated
        either way, so a topic's messages do not depend on when someone listens."""
        stamp = stamp_msg(stamp_s)
        order = np.argsort(body_ids, kind='stable')
        sel = order[tracked[order]]
        quats = matrix_to_quaternion(rotations[sel]) if len(sel) else np.zeros((0, 4))
        out: list[tuple[str, object]] = []
        array = PoseArray()
        array.header.frame_id = self.frame_id
        array.header.stamp = stamp
        transforms: list = []
        vehicle_seen = False
        want = _everything if wanted is None else wanted.__contains__
        publish_tf = self.publish_tf and want(TF_TOPIC)
        bodies_wanted = want(BODIES_TOPIC)

        def named(name: str, position: list[float], quaternion: list[float], k: int,
                  where: tuple[np.ndarray, np.ndarray]) -> Pose:
            """mocap/<name>/pose, its /tf entry and, for the vehicle body, the ground-truth odometry;
            returns the pose (one Pose object per body: PoseArray shares it, publish copies)."""
            nonlocal vehicle_seen
            topic = body_topic(name)
            if want(topic):
                msg = self._pose_stamped(name)
                pose = _pose(position, quaternion, msg.pose)
                msg.header.frame_id = self.frame_id
                msg.header.stamp = stamp
                out.append((topic, msg))
            else:  # not wanted: the Pose only (for mocap/bodies, /tf, the odometry)
                pose = _pose(position, quaternion, self._pose_stamped(name).pose)
            if publish_tf:
                transforms.append(self._transform(stamp, name, pose))
            if name == self.vehicle and not vehicle_seen:
                vehicle_seen = True
                odom = self._odometry(stamp, stamp_s, pose, where[0][k], where[1][k])  # the filter steps
                if want(VEHICLE_TOPIC):
                    out.append((VEHICLE_TOPIC, odom))
            return pose

        for k, position, quaternion in zip(sel.tolist(), positions[sel].tolist(), quats.tolist(),
                                           strict=True):
            name = self.names.get(int(body_ids[k]))
            if name is None:
                if bodies_wanted:
                    array.poses.append(_pose(position, quaternion, self._pose_slot(len(array.poses))))
            else:
                pose = named(name, position, quaternion, k, (positions, rotations))
                if bodies_wanted:
                    array.poses.append(pose)
        if hybrids is not None and self.hybrid_names:
            h_ids, h_tracked, h_positions, h_rotations = hybrids
            for k in np.argsort(h_ids, kind='stable').tolist():
                name = self.hybrid_names.get(int(h_ids[k]))
                if name is not None and h_tracked[k]:
                    quaternion = matrix_to_quaternion(h_rotations[k:k + 1])[0].tolist()
                    named(name, h_positions[k].tolist(), quaternion, k, (h_positions, h_rotations))
        if self.vehicle and not vehicle_seen:
            self.twist.reset()  # not tracked: no ground truth this frame, and no stale velocity later
        if bodies_wanted:
            out.append((BODIES_TOPIC, array))
        if transforms:
            out.append((TF_TOPIC, TFMessage(transforms=transforms)))
        if self.publish_markers and want(MARKERS_TOPIC):
            out.append((MARKERS_TOPIC, markers_cloud(self.frame_id, stamp, marker_ids, marker_positions)))
        return out

    def marker_names_message(self) -> String | None:
        """The latched mocap/marker_names message (None when no marker label is known)."""
        return String(data='\n'.join(self.marker_names)) if self.marker_names else None

    def _transform(self, stamp: Time, name: str, pose: Pose):
        tf = TransformStamped(child_frame_id=f'{self.frame_id}/{name}')
        tf.header.frame_id = self.frame_id
        tf.header.stamp = stamp
        t = tf.transform.translation
        t.x, t.y, t.z = pose.position.x, pose.position.y, pose.position.z
        tf.transform.rotation = pose.orientation
        return tf

    def _odometry(self, stamp: Time, t: float, pose: Pose, position: np.ndarray,
                  rotation: np.ndarray) -> Odometry:
        linear, angular = self.twist.update(t, position, rotation)
        odom = Odometry(child_frame_id=self.vehicle_child_frame)
        odom.header.frame_id = self.frame_id
        odom.header.stamp = stamp
        odom.pose.pose = pose
        tw = odom.twist.twist
        tw.linear.x, tw.linear.y, tw.linear.z = (float(v) for v in linear)
        tw.angular.x, tw.angular.y, tw.angular.z = (float(v) for v in angular)
        if not self.twist.valid:  # first sample: velocity unknown
            odom.twist.covariance[0::7] = [-1.0] * 6
        return odom

    def build_frame(self, stamp_s: float, frame, wanted: Container[str] | None = None
                    ) -> list[tuple[str, object]]:
        """Messages of a parsed :class:`~mocap_bridge.dtrack.DTrackFrame` (``wanted``: as :meth:`build`)."""
        return self.build(stamp_s, frame.body_ids, frame.body_tracked, frame.body_positions,
                          frame.body_rotations, frame.marker_ids, frame.marker_positions,
                          (frame.hybrid_ids, frame.hybrid_tracked, frame.hybrid_positions,
                           frame.hybrid_rotations), wanted)

    def build_recording_frame(self, stamp_s: float, recording, i: int, ids: Mapping[str, int]
                              ) -> list[tuple[str, object]]:
        """Messages of frame ``i`` of a :class:`~mocap_bridge.recording.Recording`."""
        names = list(recording.bodies)
        body_ids = np.array([ids[n] for n in names], np.int64)
        tracked = np.array([recording.bodies[n].tracked[i] for n in names], bool)
        positions = np.array([recording.bodies[n].position[i] for n in names]).reshape(-1, 3)
        rotations = np.array([recording.bodies[n].rotation[i] for n in names]).reshape(-1, 3, 3)
        mnames = [m for m in recording.markers if np.isfinite(recording.markers[m][i]).all()]
        all_markers = list(recording.markers)
        marker_ids = np.array([all_markers.index(m) + 1 for m in mnames], np.int64)
        marker_positions = np.array([recording.markers[m][i] for m in mnames]).reshape(-1, 3)
        return self.build(stamp_s, body_ids, tracked, positions, rotations, marker_ids, marker_positions)
