"""Training objectives (flow matching, diffusion), their solvers, and classifier-free guidance."""

from upp.objectives.base import ModelFn, Objective, TrainingExample, masked_mse
from upp.objectives.cfg import combine_guidance, guided_model_fn
from upp.objectives.diffusion import Diffusion
from upp.objectives.flow_matching import FlowMatching, euler_solve, linear_path

__all__ = [
    "Diffusion",
    "FlowMatching",
    "ModelFn",
    "Objective",
    "TrainingExample",
    "combine_guidance",
    "euler_solve",
    "guided_model_fn",
    "linear_path",
    "masked_mse",
]
