# Corrective actions for the outcome modes of cuboid_placement_single, one cuboid per episode (thesis table 4.1).
# Keys are the mode keys of datasets/cuboid_placement_single/modes/modes.json; list them with
#   outcome modes cuboid_placement_single
# and set one with
#   outcome label cuboid_placement_single MODE "ACTION"
success: no action
# thesis: "object on edge" (sticking out above the rim)
inside-above-rim: push towards the centre of the container
# thesis: "object outside" (fell outside the box)
outside-below-rim: regrasp and place
