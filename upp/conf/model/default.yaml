# The policy (upp.policy.Policy). Swap components with the groups below, e.g.
#   upp-train -m model/objective=flow_matching,diffusion model/conditioning=prompt,goal_image
defaults:
  - encoder: resnet34
  - denoiser: dit_paper
  - objective: flow_matching
  - conditioning: prompt
  - _self_

_target_: upp.policy.Policy
n_obs_steps: ${shape.n_obs_steps}
horizon: ${shape.horizon}
n_action_steps: ${shape.n_action_steps}
image_shape:
  - ${shape.image_height}
  - ${shape.image_width}
# Action chunk frame: absolute (paper: EE poses in the world frame), relative (positions
# relative to the current EE position) or task (relative, in the prompt's task frame: origin at the
# prompted object, x towards the second prompt point; object encoders only; see upp.policy.Policy
# and upp.models.task_frame).
action_frame: absolute
# Classifier-free guidance scale gamma (paper 5.0; 1.0 = plain conditional, one pass).
cfg_scale: 5.0
# Solver steps K; null = the objective's default (flow matching: Euler K=5 as in the paper; DDIM: 10).
num_inference_steps: null
# Prompt-aware crop (random in training, centred in eval); null = no crop.
crop_ratio: null
# Goal-image conditioning with an encoder that reads no images (lowdim) needs its own image
# encoder (an upp.models.image_encoder.ImageEncoder config); unused otherwise.
goal_image_encoder: null
# Floor on normalization ranges (nearly constant dims: EE height, two quaternion components).
min_range: 0.01

# Transformer over the T_obs observation tokens; its width is the denoiser's.
obs_encoder:
  _target_: upp.models.obs_encoder.ObservationEncoder
  _partial_: true
  dim: ${..denoiser.hidden_dim}
  num_heads: ${..denoiser.num_heads}
  num_layers: 2
  dropout: 0.0
