"""The cuboid placement tasks (SPEC A1): ``cuboid_placement`` and ``cuboid_placement_single``."""
