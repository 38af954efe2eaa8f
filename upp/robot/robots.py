"""Opening the robot ``upp-deploy`` runs on, from the ``robot`` config group.

``robot=omy``: the OM-Y backend to ``robot.url``. ``robot=sim``: a simulated OM-Y server started in
this process (:class:`~upp.robot.sim_server.SimServerThread`), then the same backend to its URL,
so the policy meets exactly the client path of the real arm; the simulation also judges the
episode (success, continuous errors), which a real rig cannot.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from omegaconf import DictConfig, OmegaConf

from upp.robot.omy import OmyBackend, OmyConfig

KINDS = ("omy", "sim")


def omy_config(node: DictConfig | dict[str, Any], **changes: Any) -> OmyConfig:
    """The :class:`OmyConfig` of a ``robot`` group node (its other keys ignored)."""
    raw = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else dict(node)
    names = {f.name for f in dataclasses.fields(OmyConfig)}
    values = {k: v for k, v in raw.items() if k in names}
    if "joint_names" in values:
        values["joint_names"] = tuple(values["joint_names"])
    return OmyConfig(**{**values, **changes})


@dataclass
class Robot:
    """An open robot: its backend, where it is, and (simulation only) how the episode goes."""

    backend: OmyBackend
    url: str
    sim: Any = None  # the SimServerThread of robot=sim
    extra: dict[str, Any] = field(default_factory=dict)

    def arm(self, fn: Any) -> Any:
        """``fn(simulated arm)`` run in the simulation's thread (robot=sim only)."""
        if self.sim is None:
            raise ValueError("this needs the simulated OM-Y (robot=sim)")
        return self.sim.call(lambda: fn(self.sim.sim.robot))

    def progress(self) -> str:
        """A short status for the progress line (simulation: the goal error)."""
        return "" if self.sim is None else self.arm(lambda arm: arm.progress())

    def done(self) -> bool:
        """True once the simulated task succeeded (with ``server.stop_on_success``); never on a real arm."""
        return bool(self.extra.get("stop_on_success")) and self.arm(lambda arm: arm.evaluate().success)

    def evaluation(self) -> dict[str, Any]:
        """The simulation's verdict for the summary (``{}`` on a real arm)."""
        if self.sim is None:
            return {}
        c = self.sim.sim.counters
        server = {
            "sim_time_s": round(self.sim.sim.sim_time_s, 3),
            "lag_s": round(c.lag_s, 3),
            "trajectories": c.trajectories,
            "refused": c.refused,
            "joint_states": c.joint_states,
            "images": c.images,
        }
        return {"sim": self.arm(lambda arm: arm.summary()), "sim_server": server}


@contextmanager
def open_robot(node: DictConfig, needs_objects: bool) -> Iterator[Robot]:
    """The configured robot, connected; closed (and a simulated server stopped) on exit."""
    from upp.robot.kinematics import OmyKinematics

    kind = str(node.get("kind"))
    if kind not in KINDS:
        raise ValueError(f"robot.kind must be one of {list(KINDS)}, got {kind!r}")
    if kind == "omy":
        config = omy_config(node)
        if needs_objects and not config.object_poses_topic:
            raise ValueError(
                "the policy reads object poses (observation.environment_state) but robot.object_poses_topic "
                "is null: give the topic of an object tracker (geometry_msgs/PoseArray), or deploy a "
                "camera policy (experiment=cpu_vision)"
            )
        backend = OmyBackend(config, OmyKinematics(tuple(node.base_pos_m)))
        try:
            yield Robot(backend, config.url)
        finally:
            backend.close()
        return
    from upp.robot.sim_arm import SimArm, SimArmConfig
    from upp.robot.sim_server import SimServerConfig, SimServerThread

    server = dict(OmegaConf.to_container(node.server, resolve=True))
    arm_keys = {f.name for f in dataclasses.fields(SimArmConfig)}
    server_keys = {f.name for f in dataclasses.fields(SimServerConfig)}
    unknown = sorted(set(server) - arm_keys - server_keys - {"stop_on_success"})
    if unknown:
        raise ValueError(
            f"robot.server has unknown keys {unknown}; expected {sorted(arm_keys | server_keys)}"
        )
    arm_cfg = SimArmConfig(**{k: v for k, v in server.items() if k in arm_keys})
    server_cfg = SimServerConfig(**{k: v for k, v in server.items() if k in server_keys})
    omy = omy_config(node)
    with SimServerThread(lambda: SimArm(arm_cfg), omy, server_cfg) as sim:
        base = sim.call(lambda: sim.sim.robot.base_pos_m)  # the client's kinematics: where the sim's arm is
        backend = OmyBackend(dataclasses.replace(omy, url=sim.url), OmyKinematics(base))
        try:
            yield Robot(
                backend, sim.url, sim, {"stop_on_success": bool(server.get("stop_on_success", False))}
            )
        finally:
            backend.close()
