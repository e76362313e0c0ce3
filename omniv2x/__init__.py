"""OmniV2X: a generative planner for V2X cooperative driving (torch only).

Builds on "OmniV2X: A Generative Foundation Planner for Efficient End-to-End Cooperative
Driving" (Peng et al., arXiv:2606.21165), Sec. III. This package never
imports the simulator (`coopdrive`): it trains on any data that yields its batch tensors
(documented in omniv2x/context.py).

    import omniv2x
    model = omniv2x.build_planner("small")            # rectified-flow planner
    baseline = omniv2x.build_planner("small", kind="ar")
    losses = model.loss(batch)                         # {"loss": ..., ...}
    disp = model.sample(batch, steps=20)               # (B, 6, 2) metres
    omniv2x.save_planner(model, "runs/x/planner")
    model = omniv2x.load_planner("runs/x/planner")
    omniv2x.train(model, omniv2x.stack_samples(dataset), omniv2x.TrainConfig(steps=2000), "runs/x")
"""

from . import ar as _ar  # noqa: F401  (registers kind "ar")
from . import flow as _flow  # noqa: F401  (registers kind "flow")
from .ar import ARPlanner
from .checkpoint import CheckpointError, InitReport, init_from_checkpoint, load_planner, read_config, save_planner
from .config import PRESETS, PlannerConfig, get_preset, register_preset
from .flow import FlowPlanner
from .planner import KINDS, PlannerBase, build_planner, register_kind
from .sampling import StochasticPlan
from .targets import displacements_to_waypoints, waypoints_to_displacements
from .train import TrainConfig, TrainingError, TrainResult, stack_samples, train

__all__ = [
    "ARPlanner", "CheckpointError", "FlowPlanner", "InitReport", "KINDS", "PRESETS", "PlannerBase",
    "PlannerConfig", "StochasticPlan", "build_planner", "displacements_to_waypoints",
    "get_preset", "init_from_checkpoint", "load_planner", "read_config", "register_kind",
    "register_preset", "save_planner", "stack_samples", "train", "TrainConfig", "TrainingError", "TrainResult",
    "waypoints_to_displacements",
]
