# Paper: N=8 alternating self-/cross-attention DiT blocks, hidden 512, 8 heads.
_target_: upp.models.dit.DiT
_partial_: true
hidden_dim: 512
depth: 8
num_heads: 8
mlp_ratio: 4.0
time_scale: 1000.0
