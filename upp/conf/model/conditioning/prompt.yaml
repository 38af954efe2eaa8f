# Visual prompt: the 8-D goal vector (task one-hot + u1 + u2 / direction); null goal w.p. 0.1.
_target_: upp.models.conditioning.PromptConditioner
_partial_: true
dropout_prob: 0.1
