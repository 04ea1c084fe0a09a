"""Depth shards serialised on the worker: MCAP views in Foxglove's schemas, and Parquet bytes.

MCAP: so a user can scrub through the frames in Foxglove.

One frame per episode at log time ``episode / 10`` s (so a frame has the same time
whatever shard holds it): the depth image (``16UC1``, millimetres, 0 = none; Foxglove's
Image panel colour-maps it), its ``CameraCalibration`` (which also lets the 3D panel
project the image), the instance mask as a colour image, a point cloud of every k-th
pixel in the camera frame, and the world -> camera transform on ``/tf`` so the cloud
sits in the scene. Tasks with a frame before the release (the YCB tasks) also get that
depth image, on ``/depth/before_image``: the pair the ``change`` channel is made of.
Layout in :data:`schemas.depth.FRAMES_MCAP_V2`.

Parquet (:func:`parquet_bytes`): the shard tables are compressed on the worker, so the
client only writes bytes (as for MCAP) and the stages work on a cluster without a
shared file system. :func:`worker_setup` prepares a worker process for image work.
"""

from __future__ import annotations

import colorsys
import ctypes
import sys
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from pipeline.errors import SchemaError
from pipeline.mcap_io import McapShardWriter
from pipeline.provenance import METADATA_KEY, Provenance
from schemas.depth import FLAG_OK, FRAMES_MCAP_V2
from schemas.table import TableSchema
from stages.depth.camera import Intrinsics, pixel_rays
from stages.depth.viewpoint import CameraPose

FRAME_PERIOD_NS = 100_000_000  # 0.1 s of log time per episode index
CAMERA, WORLD = "camera", "world"
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc mallopt parameters
ROW_GROUP_ROWS = 16


def worker_setup() -> None:
    """Make a (dask worker) process fit for frame-sized numpy work; idempotent.

    - One OpenCV thread: the runner starts one worker process per core.
    - glibc malloc thresholds: dask's nanny sets ``MALLOC_TRIM_THRESHOLD_=65536`` in its
      workers, which also freezes glibc's mmap threshold at 128 KiB, so every
      image-sized temporary array (0.3-1.2 MB) is mmap-ed, page-faulted in and unmapped,
      which slowed a frame a lot (docs/performance.md, "Measured choices"). Serving such
      arrays from the heap (and trimming it only above 256 MiB) restores the speed of a
      plain process.
    """
    cv2.setNumThreads(1)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6")
        except OSError:  # not glibc: nothing to tune
            return
        libc.mallopt(_M_MMAP_THRESHOLD, 32 << 20)  # glibc's maximum on 64-bit
        libc.mallopt(_M_TRIM_THRESHOLD, 256 << 20)


@dataclass(frozen=True)
class FrameView:
    """What the view of one frame needs (images in the layout of :mod:`schemas.depth`)."""

    episode: int
    flag: str
    depth_mm: np.ndarray  # uint16 (height, width), 0 = none
    mask: np.ndarray  # uint8 (height, width) instance ids
    pose: CameraPose
    before_depth_mm: np.ndarray | None = None  # uint16 (height, width): the view just before the release


@lru_cache(maxsize=1)
def _palette() -> np.ndarray:
    """rgb8 colour of every instance id: black nothing, brown ground, blue container, hues for objects."""
    lut = np.zeros((256, 3), dtype=np.uint8)
    lut[1] = (140, 102, 64)
    lut[2] = (41, 89, 204)  # the container's colour in the trajectory view
    for i in range(3, 256):
        r, g, b = colorsys.hsv_to_rgb(((i - 3) * 0.618034) % 1.0, 0.75, 0.95)  # golden-ratio hues
        lut[i] = (int(r * 255), int(g * 255), int(b * 255))
    lut = np.ascontiguousarray(lut.reshape(256, 1, 3))  # the shape cv2.LUT takes for 3 channels
    lut.setflags(write=False)
    return lut


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def calibration(intr: Intrinsics, ns: int) -> CameraCalibration:
    """Pinhole calibration of ``intr`` (no distortion), frame ``camera``."""
    k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    p = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return CameraCalibration(timestamp=_stamp(ns), frame_id=CAMERA, width=intr.width, height=intr.height,
                             distortion_model="plumb_bob", D=[0.0] * 5, K=k, R=[1, 0, 0, 0, 1, 0, 0, 0, 1], P=p)


def point_cloud(depth_mm: np.ndarray, intr: Intrinsics, stride_px: int, ns: int) -> PointCloud:
    """Every ``stride_px``-th pixel with a depth, back-projected (camera frame, float32 x y z)."""
    rays = pixel_rays(intr)[::stride_px, ::stride_px]
    z = depth_mm[::stride_px, ::stride_px].astype(np.float32) * np.float32(1e-3)
    points = (rays * z[..., None])[z > 0].astype("<f4")
    fields = [PackedElementField(name=n, offset=4 * i, type=PackedElementField.FLOAT32) for i, n in enumerate("xyz")]
    return PointCloud(timestamp=_stamp(ns), frame_id=CAMERA,
                      pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
                      point_stride=12, fields=fields, data=points.tobytes())


def _depth_image(depth_mm: np.ndarray, ns: int) -> RawImage:
    """A uint16 depth image (mm, 0 = none) as a Foxglove ``16UC1`` image in the camera frame."""
    height, width = depth_mm.shape
    return RawImage(timestamp=_stamp(ns), frame_id=CAMERA, width=width, height=height, encoding="16UC1",
                    step=2 * width, data=depth_mm.astype("<u2", copy=False).tobytes())


def _transform(pose: CameraPose, ns: int) -> FrameTransforms:
    w, x, y, z = pose.quaternion_wxyz()
    p = pose.position
    return FrameTransforms(transforms=[FrameTransform(
        timestamp=_stamp(ns), parent_frame_id=WORLD, child_frame_id=CAMERA,
        translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])), rotation=Quaternion(x=x, y=y, z=z, w=w),
    )])


def frames_shard(frames: list[FrameView], intr: Intrinsics, provenance: Provenance, point_stride_px: int) -> bytes:
    """Serialise the frames of one shard as MCAP bytes (frames in episode order).

    Frames whose images are all zero (the camera sat inside an object, or it saw
    nothing) are left out; the ``flags`` metadata record names every flagged frame.

    Args:
        frames: The shard's frames.
        intr: Their intrinsics.
        provenance: Stamped into the file's metadata.
        point_stride_px: Pixel spacing of the point cloud; 0 leaves the cloud out.
    """
    writer = McapShardWriter(FRAMES_MCAP_V2, provenance)
    palette = _palette()
    for frame in sorted(frames, key=lambda f: f.episode):
        if not frame.depth_mm.any():
            continue
        ns = frame.episode * FRAME_PERIOD_NS
        height, width = frame.depth_mm.shape
        writer.write("/tf", _transform(frame.pose, ns), ns)
        writer.write("/depth/calibration", calibration(intr, ns), ns)
        writer.write("/depth/image", _depth_image(frame.depth_mm, ns), ns)
        if frame.before_depth_mm is not None:
            writer.write("/depth/before_image", _depth_image(frame.before_depth_mm, ns), ns)
        # cv2.LUT on a 3-channel copy: several times faster than numpy fancy indexing.
        colours = cv2.LUT(cv2.merge([frame.mask] * 3), palette)
        writer.write("/depth/instances", RawImage(timestamp=_stamp(ns), frame_id=CAMERA, width=width, height=height,
                                                  encoding="rgb8", step=3 * width, data=colours.tobytes()), ns)
        if point_stride_px > 0:
            writer.write("/depth/points", point_cloud(frame.depth_mm, intr, point_stride_px, ns), ns)
    flagged = {str(f.episode): f.flag for f in frames if f.flag != FLAG_OK}
    writer.add_metadata("flags", flagged)
    episodes = [f.episode for f in frames]
    writer.add_metadata("shard", {"first_episode": str(min(episodes, default=-1)),
                                  "last_episode": str(max(episodes, default=-1)), "frames": str(len(frames))})
    return writer.finish()


def parquet_bytes(table: pa.Table, schema: TableSchema, provenance: Provenance) -> bytes:
    """``table`` as a Parquet file of ``schema`` stamped with ``provenance``, in memory.

    The same layout and stamp as :func:`pipeline.artefacts.write_parquet`, with one
    difference: binary (image) columns are not dictionary-encoded. Every image is
    distinct, and Arrow's attempt to dictionary-encode them, then its fallback, made a
    frame several times slower to read and slower to write (docs/performance.md). Write the bytes with :func:`pipeline.mcap_io.write_bytes_atomic`.

    Raises:
        SchemaError: The table's columns are not the schema's.
    """
    expected = schema.column_names()
    if sorted(table.column_names) != sorted(expected):
        raise SchemaError(f"table does not match {schema.id}: columns {table.column_names}, expected {expected}")
    table = table.select(expected).cast(schema.arrow())
    stamped = provenance.for_schema(schema.name, schema.version)
    table = table.replace_schema_metadata({METADATA_KEY: stamped.to_json()})
    sink = pa.BufferOutputStream()
    dictionary = [c.name for c in schema.columns if not pa.types.is_binary(c.type)]
    # Row groups of 16 rows: a reader (a torch Dataset) can fetch a few images without
    # decompressing a whole shard.
    pq.write_table(table, sink, compression="zstd", use_dictionary=dictionary, row_group_size=ROW_GROUP_ROWS,
                   write_page_checksum=True)
    return sink.getvalue().to_pybytes()
