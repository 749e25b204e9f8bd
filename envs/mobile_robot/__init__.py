"""MobileRobot (SPEC section 5) in pure JAX: maps, planner, lidar, dynamics,
rewards, the environment (``env.MobileRobot``) and a matplotlib renderer."""

from envs.mobile_robot.env import MobileRobot

__all__ = ["MobileRobot"]
