"""Synthetic depth: camera model, Kinect v1 sensor model, plane removal, noise statistics.

Pure array functions on depth images in metres (float32, NaN = no measurement) in the
OpenCV camera frame (x right, y down, z forward). Submodules:

- :mod:`stages.depth.camera`: :class:`Intrinsics`, pixel rays, back-projection, projection;
- :mod:`stages.depth.kinect`: :func:`simulate_kinect` (its parameters: :mod:`stages.depth.kinect_params`,
  its effects: :mod:`stages.depth.effects`), uint16 mm I/O;
- :mod:`stages.depth.planes`: RANSAC ground-plane removal;
- :mod:`stages.depth.viewpoint`, :mod:`stages.depth.raycast`, :mod:`stages.depth.triangle_caster`:
  camera poses and ideal depth by ray casting;
- :mod:`stages.depth.bitmap`, :mod:`stages.depth.sobel`, :mod:`stages.depth.container_frame`:
  network inputs from depth;
- :mod:`stages.depth.patch_stats`: the patch-fit noise protocol and quantisation step.

Import each name from its module.
"""
