"""Double DQN planner: agent, replay, training with checkpoints, the paper's evaluation."""

from hsr.rl.agent import DDQNAgent, QNetwork, double_q_target
from hsr.rl.config import RECIPES, DDQNConfig, SelectConfig
from hsr.rl.evaluate import evaluate, success_rate
from hsr.rl.policy import load_policy, resolve_policy, save_policy, shipped_policies
from hsr.rl.replay import ReplayBuffer
from hsr.rl.rollout import Rollout
from hsr.rl.train import train

__all__ = [
    "DDQNAgent",
    "QNetwork",
    "double_q_target",
    "DDQNConfig",
    "SelectConfig",
    "RECIPES",
    "Rollout",
    "ReplayBuffer",
    "train",
    "evaluate",
    "success_rate",
    "load_policy",
    "save_policy",
    "resolve_policy",
    "shipped_policies",
]
