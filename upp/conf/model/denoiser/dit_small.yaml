# CPU-sized DiT: 6 blocks, hidden 256.
_target_: upp.models.dit.DiT
_partial_: true
hidden_dim: 256
depth: 6
num_heads: 4
mlp_ratio: 4.0
time_scale: 1000.0
