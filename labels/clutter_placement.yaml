# Corrective actions for the outcome modes of clutter_placement (thesis table 4.2, as table 4.1).
# Keys are the mode keys of datasets/clutter_placement/modes/modes.json; list them with
#   outcome modes clutter_placement
# and set one with
#   outcome label clutter_placement MODE "ACTION"
success: no action
# thesis: the bottle's centroid held above the rim (on the rim, or propped on clutter)
inside-above-rim: push towards the centre of the container
# thesis: the bottle's centroid outside the bin in XY
outside-below-rim: regrasp and place
