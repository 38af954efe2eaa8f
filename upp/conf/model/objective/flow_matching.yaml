# Conditional flow matching, tau=0 noise -> tau=1 data, forward Euler (paper).
_target_: upp.objectives.flow_matching.FlowMatching
time_sampling: uniform  # or beta (beta_a, beta_b)
beta_a: 1.0
beta_b: 1.5
default_num_steps: 5
