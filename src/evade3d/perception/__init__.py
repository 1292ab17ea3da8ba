"""Perception: motion of the sensed objectPoints (Kim 2022, Section 4)."""

from evade3d.perception.icp import IcpResult, robust_icp
from evade3d.perception.paper import MotionEstimate, MotionStatus, PaperVelocityEstimator

__all__ = [
    "IcpResult",
    "MotionEstimate",
    "MotionStatus",
    "PaperVelocityEstimator",
    "robust_icp",
]
