"""Demonstration data, a pure dataset library: LeRobot v3.0 datasets (write, read, validate),
frame caches, training windows, statistics, the DataModule. It imports neither the simulator nor
evaluation; collection is ``upp.collect``. Reference: docs/data.md."""

__all__ = [
    "annotate",
    "atomic",
    "cache",
    "checks",
    "cli",
    "datamodule",
    "derive",
    "episode",
    "episodes_table",
    "feature_map",
    "layout",
    "plan",
    "reader",
    "resample",
    "sampler",
    "stats",
    "synthetic",
    "values",
    "video",
    "windows",
    "writer",
]
