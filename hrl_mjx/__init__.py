"""hrl_mjx: hierarchical PPO for robot grasping, with the grasp scene stepped in parallel by MJX."""

__version__ = "0.1.0"
