# Goal-image baseline: the goal image through the same image backbone; null = all-zero image.
_target_: upp.models.conditioning.GoalImageConditioner
_partial_: true
dropout_prob: 0.1
