"""The grasp scene (MJCF under assets/) and its brax-API environment."""

from hrl_mjx.envs.grasp import GraspConfig, GraspEnv, arm_ik, default_config

__all__ = ["GraspConfig", "GraspEnv", "arm_ik", "default_config"]
