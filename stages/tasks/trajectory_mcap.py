"""Trajectory shards as MCAP in Foxglove's schemas, so a user can watch the episodes play.

Within a shard, episodes play back to back: episode k starts ``GAP_S`` after the previous
one ended. Each starts with a ``foxglove.SceneUpdate`` that clears the last episode and
draws the container, the ground patch and the objects as cubes locked to their frames;
``foxglove.FrameTransforms`` messages then move the object frames at the recording rate.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from pipeline.mcap_io import McapShardWriter
from pipeline.provenance import Provenance
from schemas.table import McapProfile
from stages.tasks.base import EpisodeResult, SceneBox

GAP_S = 0.5  # pause between episodes in playback (s)
WORLD = "world"


def _timestamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _transform(stamp: Timestamp, child: str, x: float, y: float, z: float, qw: float, qx: float, qy: float,
               qz: float) -> FrameTransform:
    """``child``'s pose in the world frame (m; unit quaternion), from Python floats."""
    return FrameTransform(
        timestamp=stamp, parent_frame_id=WORLD, child_frame_id=child,
        translation=Vector3(x=x, y=y, z=z), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw),
    )


def _entity(ns: int, box: SceneBox) -> SceneEntity:
    w, x, y, z = box.quaternion_wxyz
    r, g, b, a = box.rgba
    cube = CubePrimitive(
        pose=Pose(position=Vector3(x=box.position[0], y=box.position[1], z=box.position[2]),
                  orientation=Quaternion(x=x, y=y, z=z, w=w)),
        size=Vector3(x=float(box.size[0]), y=float(box.size[1]), z=float(box.size[2])),
        color=Color(r=r, g=g, b=b, a=a),
    )
    return SceneEntity(timestamp=_timestamp(ns), frame_id=box.frame, id=box.entity, frame_locked=True, cubes=[cube])


def _write_episode(writer: McapShardWriter, result: EpisodeResult, start_ns: int) -> int:
    """Log one episode from ``start_ns``; returns the time its playback ends (ns)."""
    stamp = _timestamp(start_ns)
    static = [_transform(stamp, frame, *map(float, (*p, *q))) for frame, (p, q) in result.static_frames.items()]
    writer.write("/tf", FrameTransforms(transforms=static), start_ns)
    update = SceneUpdate(
        deletions=[SceneEntityDeletion(timestamp=_timestamp(start_ns), type=SceneEntityDeletion.ALL)],
        entities=[_entity(start_ns, box) for box in result.scene],
    )
    end_ns = start_ns
    episode = result.episode["episode"]
    poses = np.asarray(result.trajectory_poses, dtype=float)
    frames = [f"e{episode}/o{i}" for i in range(poses.shape[1])]
    # Python floats and ints up front, not numpy scalars: the same messages, built about twice as fast.
    offsets_ns = np.round(np.asarray(result.trajectory_times_s, dtype=float) * 1e9).astype(np.int64)
    for offset_ns, frame_poses in zip(offsets_ns.tolist(), poses.tolist()):
        ns = start_ns + offset_ns
        stamp = _timestamp(ns)
        transforms = [_transform(stamp, frame, *pose) for frame, pose in zip(frames, frame_poses)]
        writer.write("/tf", FrameTransforms(transforms=transforms), ns)
        if ns == start_ns:
            writer.write("/scene", update, ns)
        end_ns = ns
    return end_ns


def trajectory_shard(results: Iterable[EpisodeResult], profile: McapProfile, provenance: Provenance) -> bytes:
    """Serialise the episodes of one shard as MCAP bytes (messages in time order)."""
    writer = McapShardWriter(profile, provenance)
    start_ns = 0
    first = last = None
    for result in results:
        end_ns = _write_episode(writer, result, start_ns)
        start_ns = end_ns + int(GAP_S * 1e9)
        first = result.episode["episode"] if first is None else first
        last = result.episode["episode"]
    writer.add_metadata("shard", {"first_episode": str(first), "last_episode": str(last)})
    return writer.finish()
