"""CM layer: control models as data, with load/save/validate."""

from control_models.io import control_model_text, load_control_model, save_control_model
from control_models.model import FORMAT, ControlModel, build_control_model, rollout

__all__ = [
    "FORMAT",
    "ControlModel",
    "build_control_model",
    "control_model_text",
    "load_control_model",
    "rollout",
    "save_control_model",
]
