# Overlay: the residual starts wider on the gripper: std 0.61 (the reference's, for every
# dimension) on the gripper command, 0.2 (this project's residual default) on the three position
# deltas. The Fetch fingers are position actuators driven relative to their own position
# (ctrl = finger qpos + command, clipped to [0, 0.2] m), so any command below about -0.03 closes
# them; the closed-loop decoder commands -1 while it carries a block, so opening the gripper takes
# a residual of about +1: five stds at 0.2, under two at 0.61. On Pyramid Stack the demonstrations
# release the block only on the goal at table height, and the runs that plateau fail mostly with
# the block still held above or on the blue block (reskill evaluate --outcomes); the one seed that
# learned (block, seed 0) never opens the gripper: it presses the block onto the blue one until a
# finger is forced open. Slippery Push holds the gripper shut, so there it changes nothing.
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/gripper_residual_std.yaml
ll:
  init_log_std: [-1.6, -1.6, -1.6, -0.5]
