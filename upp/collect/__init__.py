"""Demonstration collection, an application like evaluation: scripted experts (and, for recovery
data, a trained policy driving first) in the simulator, written as LeRobot v3 datasets."""

__all__ = ["collect", "takeover"]
