"""The cuboid placement tasks (SPEC A1): ``cuboid_placement`` and ``cuboid_placement_single``."""

from stages.tasks.cuboid import task  # noqa: F401 - registers cuboid_placement, cuboid_placement_single
