"""quadsim: batch experiment runner for quadrotor control research."""

__version__ = "0.1.0"
