"""Learning agents that run on the twin's environments."""

from softtwin.agents.qlearning import (
    EpsilonSchedule,
    QLearningAgent,
    QLearningResult,
    load_q_table,
    train_q_learning,
    train_speed_selection,
)

__all__ = [
    "EpsilonSchedule",
    "QLearningAgent",
    "QLearningResult",
    "load_q_table",
    "train_q_learning",
    "train_speed_selection",
]
