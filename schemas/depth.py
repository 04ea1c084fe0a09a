"""Synthetic depth frames, their Foxglove view, and the preprocessed network inputs.

Frames and units (see :mod:`stages.depth.camera`): the *camera frame* is OpenCV's (x to
the right of the image, y down, z forward along the optical axis), metres; the *world
frame* is the task's (z up, ground plane z = 0), which is also the *tabletop frame*
the bitmaps are measured in. Pixel (u, v) = (column, row), the centre of the top-left
pixel at (0, 0).

Image columns are raw little-endian bytes in C (row-major) order, with their shape in
other columns, so a reader does ``np.frombuffer(row["depth_mm"], "<u2").reshape(h, w)``:

- ``depth_mm``: uint16 depth z in millimetres, **0 = no measurement** (shadow, dropout,
  out of range, grazing, nothing hit, removed ground plane); NaN never appears.
- ``mask``: uint8 instance ids of the *clean* ray cast (before the sensor model):
  0 = nothing hit, 1 = ground, 2 = container, 3 + i = object i of the episode.
- ``input``: float32 (channels, height, width); every channel normalised about half
  the bit depth B: (value - 2^(B-1)) / 2^(B-1), so it lies in [-1, 1]
  (:mod:`stages.depth.sobel`).
- ``mode_map``: uint8 (height, width) class indices of ``classes.parquet``
  (:data:`CLASS_BACKGROUND`, :data:`CLASS_CONTAINER`, then one per mode; 255 = ignore).
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, McapProfile, TableSchema

_I64, _F64, _STR, _BIN = pa.int64(), pa.float64(), pa.string(), pa.binary()


# Instance-mask values of the ray cast.
MASK_NOTHING, MASK_GROUND, MASK_CONTAINER, MASK_FIRST_OBJECT = 0, 1, 2, 3

# Frame flags: preprocessing skips every frame not FLAG_OK (and counts it). The depth of
# camera_inside_object and sees_nothing frames is all zero (their mask too when the camera
# is inside); container_out_of_view frames keep their images.
FLAG_OK = "ok"
FLAG_CAMERA_INSIDE = "camera_inside_object"  # the sampled camera sits inside a geom or below the ground
FLAG_SEES_NOTHING = "sees_nothing"  # fewer valid pixels than render.min_valid_pixels
FLAG_NO_CONTAINER = "container_out_of_view"  # no container pixel in the clean mask
FLAGS = (FLAG_OK, FLAG_CAMERA_INSIDE, FLAG_SEES_NOTHING, FLAG_NO_CONTAINER)

# Class indices of the preprocessed mode maps; modes follow from index 2 (classes.parquet).
CLASS_BACKGROUND, CLASS_CONTAINER, CLASS_FIRST_MODE, CLASS_IGNORE = 0, 1, 2, 255

FRAMES_V2 = TableSchema(
    name="depth.frames",
    version=2,
    doc="One synthetic Kinect v1 frame per episode that ended 'ok': depth (mm), instance mask and camera.",
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("flag", _STR, "", "ok | camera_inside_object | sees_nothing | container_out_of_view"),
        Column("n_objects", _I64, "", "objects in the episode (mask ids 3 .. 2 + n_objects)"),
        Column("width", _I64, "px", "image width"),
        Column("height", _I64, "px", "image height"),
        Column("fx", _F64, "px", "focal length along x"),
        Column("fy", _F64, "px", "focal length along y"),
        Column("cx", _F64, "px", "principal point column"),
        Column("cy", _F64, "px", "principal point row"),
        Column("depth_mm", _BIN, "mm", "uint16 LE (height, width) depth z, 0 = no measurement"),
        Column("mask", _BIN, "", "uint8 (height, width): 0 nothing, 1 ground, 2 container, 3+i object i"),
        Column("before_depth_mm", _BIN, "mm",
               "uint16 LE (height, width) depth of the same view just before the release (the settled clutter or "
               "stack, the released object not yet there), its own sensor noise; null where the task has none"),
        Column("world_to_camera", pa.list_(_F64, 16), "m", "4x4 row-major pose mapping world points to the camera frame"),
        Column("camera_x_m", _F64, "m", "camera position x, world frame"),
        Column("camera_y_m", _F64, "m", "camera position y, world frame"),
        Column("camera_z_m", _F64, "m", "camera position z, world frame"),
        Column("distance_m", _F64, "m", "sampled distance from the target point"),
        Column("elevation_deg", _F64, "deg", "sampled elevation of the camera above the target's horizon"),
        Column("azimuth_deg", _F64, "deg", "sampled azimuth about world z, from the container's x axis"),
        Column("target_x_m", _F64, "m", "look-at point x (container centre + jitter), world frame"),
        Column("target_y_m", _F64, "m", "look-at point y, world frame"),
        Column("target_z_m", _F64, "m", "look-at point z, world frame"),
        Column("plane_a", _F64, "", "fitted ground plane a x + b y + c z + d = 0, camera frame (null: not removed)"),
        Column("plane_b", _F64, "", "plane b (unit normal towards the camera)"),
        Column("plane_c", _F64, "", "plane c"),
        Column("plane_d", _F64, "m", "plane d: the camera's height above the fitted plane"),
        Column("plane_error_deg", _F64, "deg", "angle between the fitted and the true ground normal (null: not removed)"),
        Column("valid_share", _F64, "", "share of pixels with a depth (after the sensor model and plane removal)"),
        Column("plane_removed_share", _F64, "", "share of pixels removed as ground plane"),
        Column("container_u_min_px", _F64, "px", "projected container box: smallest u (may lie outside the image)"),
        Column("container_v_min_px", _F64, "px", "smallest v"),
        Column("container_u_max_px", _F64, "px", "largest u"),
        Column("container_v_max_px", _F64, "px", "largest v"),
    ),
)

FRAMES_MCAP_V2 = McapProfile(
    name="depth.frames_view",
    version=2,
    doc=(
        "The frames of one shard for scrubbing in Foxglove, one frame per 0.1 s of log time"
        " (time = episode index / 10 s). Frame ids: 'world', 'camera'. Frames with an all-zero"
        " depth image are left out; the 'flags' metadata record lists every flagged frame."
    ),
    topics=(
        ("/depth/image", "foxglove.RawImage", "16UC1 depth in mm, 0 = no measurement"),
        ("/depth/before_image", "foxglove.RawImage",
         "16UC1 depth of the same view just before the release, mm (tasks with a frame before: the YCB tasks)"),
        ("/depth/calibration", "foxglove.CameraCalibration", "pinhole intrinsics, no distortion"),
        ("/depth/instances", "foxglove.RawImage", "rgb8 colour-coded instance mask"),
        ("/depth/points", "foxglove.PointCloud", "every k-th pixel back-projected, camera frame (optional)"),
        ("/tf", "foxglove.FrameTransforms", "world -> camera pose of the frame"),
    ),
)

PREPROCESSED_V1 = TableSchema(
    name="depth.preprocessed",
    version=1,
    doc="Network inputs and targets of every frame flagged 'ok': crop around the container, bitmap, Sobel.",
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("input", _BIN, "", "float32 LE (channels, height, width), normalised to [-1, 1] about 2^(B-1)"),
        Column("input_shape", pa.list_(_I64, 3), "px", "[channels, height, width] of input"),
        Column("input_dtype", _STR, "", "numpy dtype string of input ('<f4')"),
        Column("channels", _STR, "", "channel names, comma-separated: 'gx,gy,magnitude' or 'gx,gy,depth'"),
        Column("mode_map", _BIN, "", "uint8 (height, width) class index per pixel (classes.parquet), 255 = ignore"),
        Column("mode_map_shape", pa.list_(_I64, 2), "px", "[height, width] of mode_map"),
        Column("image_class", _I64, "", "class index of the image's judged object (null unless exactly one object is judged)"),
        Column("image_mode", _STR, "", "mode name of the judged object (null unless exactly one object is judged)"),
        Column("n_objects", _I64, "", "objects in the episode"),
        Column("crop_u_px", _I64, "px", "left column of the crop in the depth image (may be < 0: zero padding)"),
        Column("crop_v_px", _I64, "px", "top row of the crop"),
        Column("crop_width_px", _I64, "px", "crop width before resizing"),
        Column("crop_height_px", _I64, "px", "crop height before resizing"),
        Column("valid_share", _F64, "", "share of crop pixels with a depth"),
    ),
)

SUITE_FRAMES_FILE = "frames.parquet"  # in each family's folder of datasets/<task>/suite/preprocessed/
SUITE_FRAMES_V1 = TableSchema(
    name="depth.suite_frames",
    version=1,
    doc="Every frame of one robustness-suite family with its render flag: those not 'ok' have no network "
        "input and count as misjudged (stages/imaging/suite.py).",
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("flag", _STR, "", "the render's flag of the family's frame ('ok' or why it has no input)"),
    ),
)

CLASSES_V1 = TableSchema(
    name="depth.classes",
    version=1,
    doc="The class index layout of mode_map and image_class.",
    columns=(
        Column("class_index", _I64, "", "0 background, 1 container, 2.. the modes (255 = ignore, not listed)"),
        Column("name", _STR, "", "'background', 'container', or the mode name"),
        Column("kind", _STR, "", "background | container | mode"),
        Column("placements", _I64, "", "judged placements of this mode (0 for background and container)"),
    ),
)
