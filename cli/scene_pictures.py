"""Pictures of final scenes for labellers: MuJoCo's renderer, headless (EGL, CPU).

The judged object is drawn orange, the other objects grey, the container blue, the
ground brown. The camera looks at the midpoint of the container and the judged object
from above and to the side, far enough back to frame both.
"""

from __future__ import annotations

import base64
import math

import cv2
import mujoco
import numpy as np

from stages.tasks.base import Task
from stages.tasks.physics import PhysicsParams

HIGHLIGHT_RGBA = (1.0, 0.55, 0.0, 1.0)


class ScenePainter:
    """Renders final scenes of one task at a fixed picture size (pixels)."""

    def __init__(self, task: Task, physics: PhysicsParams, width: int = 320, height: int = 240) -> None:
        self.task, self.physics, self.width, self.height = task, physics, width, height

    def render(self, episode: dict, objects: list[dict], highlight: int | None) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of ``episode`` at rest."""
        model, data = self.task.final_scene(episode, objects, self.physics)
        if highlight is not None:
            # every geom of the object's body: a box, or the convex parts of a YCB mesh
            model.geom_rgba[model.geom_bodyid == model.body(f"o{highlight}").id] = HIGHLIGHT_RGBA
        centre = np.array([episode["container_x_m"], episode["container_y_m"], 0.0])
        target = centre
        if highlight is not None:
            obj = np.array([objects[highlight]["final_x_m"], objects[highlight]["final_y_m"], 0.0])
            target = (centre + obj) / 2
            spread = np.linalg.norm(obj - centre) / 2
        else:
            spread = 0.0
        camera = mujoco.MjvCamera()
        camera.lookat[:] = target + [0.0, 0.0, 0.1]
        camera.distance = 1.6 + 2.0 * spread + max(episode["container_inner_x_m"], episode["container_inner_y_m"])
        camera.elevation = -50.0
        camera.azimuth = math.degrees(episode["container_yaw_rad"]) + 35.0
        with mujoco.Renderer(model, self.height, self.width) as renderer:
            renderer.update_scene(data, camera)
            return renderer.render().copy()


def png_data_uri(rgb: np.ndarray) -> str:
    """A ``data:image/png;base64,...`` URI of an RGB (or single-channel) uint8 image."""
    image = rgb if rgb.ndim == 2 else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return "data:image/png;base64," + base64.b64encode(encoded.tobytes()).decode()
