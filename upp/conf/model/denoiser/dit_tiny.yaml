# Test-sized DiT: 2 blocks (one self-, one cross-attention), hidden 32.
_target_: upp.models.dit.DiT
_partial_: true
hidden_dim: 32
depth: 2
num_heads: 2
mlp_ratio: 2.0
time_scale: 1000.0
