"""The runtime layer: what runs a trained policy in a closed loop, in simulation or on a robot.

``loading`` (a ``.ckpt`` or an exported ``.pt`` -> :class:`~upp.runtime.loading.LoadedPolicy`),
``controller`` (the one receding-horizon controller) and ``guard`` (the motion guard between every
policy and every consumer). Nothing here imports the simulator.
"""

__all__ = ["controller", "guard", "loading"]
