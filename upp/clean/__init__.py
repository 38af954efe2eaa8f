"""Table cleaning (the paper's fourth experiment): ``Group`` with the pushing policy, ``Grasp``
with a multi-object Fast Graspability, oracle / VLM-like / VLM planners, open- and closed-loop
execution in a MuJoCo scene whose gripper jaws are actuated dynamic bodies, and ``upp-clean``.

Modules: ``graspability`` (the evaluation on a height map), ``heightmap`` (depth render -> top-down
map), ``plan`` (the strict plan schema and its checks), ``planners`` (oracle, VLM-like clicks),
``vlm`` (an OpenAI-compatible chat-completions client), ``env`` (the cleaning scene and gripper),
``primitives`` (Group, Grasp), ``episode`` (open / closed loop), ``report`` and ``__main__``.
"""
