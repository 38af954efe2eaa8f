# The table-cleaning suite (issue 21): four cuboids and a container, one scene per seed of the
# `cleaning` eval seed stream; every condition runs the same seeds.
name: cleaning
trials: 50
seed_offset: 0
# Run only these conditions (null: all).
only: null
conditions:
  oracle_open: {planner: oracle, loop: open, grasp_only: false}
  oracle_closed: {planner: oracle, loop: closed, grasp_only: false}
  vlm_like_closed: {planner: vlm_like, loop: closed, grasp_only: false}
  grasp_only: {planner: oracle, loop: closed, grasp_only: true}
  vlm_closed: {planner: vlm, loop: closed, grasp_only: false}
  # Group by the scripted grouping expert instead of the policy: the loop's figures with a good grouper.
  expert_closed: {planner: oracle, loop: closed, grasp_only: false, pusher: expert}
# Conditions run when `only` is null (vlm_closed needs a server, expert_closed is a reference:
# name them in `only`). A condition's `pusher` is `policy` (default) or `expert`.
default: [oracle_open, oracle_closed, vlm_like_closed, grasp_only]
