# Corrective actions for the outcome modes of stacking (thesis table 4.3).
# Keys are the mode keys of datasets/stacking/modes/modes.json; list them with
#   outcome modes stacking
# and set one with
#   outcome label stacking MODE "ACTION"
success: no action
# thesis: "placed object fell off the pile", next to an intact stack
fell-off-beside-stack: regrasp and place the last object
# thesis: "placed object knocked the pile over"
stack-knocked-over-scattered: clear the workspace and restart stacking
