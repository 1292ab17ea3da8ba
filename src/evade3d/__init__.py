"""evade3d: reactive 3D collision evasion for AUVs from sonar point clouds."""

__version__ = "0.1.0"
