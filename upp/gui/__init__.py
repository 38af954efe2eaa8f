"""The prompt page: a browser page to pick the task, click u1 and u2 on the live table-camera
image and watch a policy push (``upp-gui``, ``python -m upp.gui``; docs/gui.md).

- ``draft``: the prompt being clicked, in displayed-image pixels, converted to the policy's image
  size with :meth:`upp.prompt.Prompt.resized`;
- ``display``: the cameras rendered at the page's size, frames as websocket messages;
- ``episode``: one paced, pausable receding-horizon run with the live goal-predicate errors;
- ``recorder``: the run's video and its LeRobot-v3 dataset for download;
- ``session``: the worker thread that owns simulator, policy and run (one run at a time);
- ``server``: the aiohttp server (page, websocket, downloads, clean Ctrl-C); ``app``: ``gui(cfg)``;
- ``headless``: a headless Chromium for tests, benchmarks and screenshots.
"""
