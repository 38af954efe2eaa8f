"""Demonstration data, a pure dataset library: LeRobot v3.0 datasets (write, read, validate),
frame caches, training windows, statistics, the DataModule. It imports neither the simulator nor
evaluation; collection is ``upp.collect``. Reference: docs/data.md."""

__all__ = [
    "atomic",
    "cache",
    "checks",
    "cli",
    "datamodule",
    "episode",
    "episodes_table",
    "layout",
    "reader",
    "sampler",
    "stats",
    "synthetic",
    "values",
    "video",
    "windows",
    "writer",
]
