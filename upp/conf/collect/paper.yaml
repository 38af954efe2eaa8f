# The paper's training set (Sec. IV-B, 550 demonstrations): displacement with 1-3 blocks,
# grouping with 2-4 blocks, singulation of a touching cluster of 3 (scene presets of upp.sim.scenes).
name: paper
episodes:
  displacement: 200
  grouping: 200
  singulation: 150
scenes:
  displacement: train/displacement
  grouping: train/grouping
  singulation: train/singulation
