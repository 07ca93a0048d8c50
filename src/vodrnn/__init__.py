"""vodrnn: monocular visual odometry with learned drift reduction."""

__version__ = "0.1.0"
