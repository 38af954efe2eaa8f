"""A planner on any OpenAI-compatible chat-completions server (vLLM, Ollama, llama.cpp server,
hosted APIs), with the standard library's HTTP client (one POST per try; no SDK needed).

- Configuration (:class:`VLMConfig`): base URL, model and key from the config, else from the
  environment (``UPP_VLM_BASE_URL``, ``UPP_VLM_MODEL``, ``UPP_VLM_API_KEY``); no base URL means no
  VLM (:func:`make_planner` falls back to the oracle).
- The request: a system prompt stating the task and the schema, the table image inline as a
  base64 PNG data URL, and structured output (``response_format`` with the JSON schema) where the
  server supports it; a server that refuses ``response_format`` (HTTP 400 naming it) is asked again
  without it, and the reply is then parsed from text (code fences stripped).
- Bounded retries: a reply that fails the schema or a semantic check is answered with the
  validation error and the model tries again, at most ``max_retries`` times; a timeout or an HTTP
  error counts as a try too.
- When every try failed: :class:`VLMError` naming each failure, or, with a fallback planner,
  the fallback's plan (its ``source`` says so and ``last_errors`` keeps the reasons).
"""

from __future__ import annotations

import base64
import json
import logging
import os
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from upp.clean.plan import PLAN_SCHEMA, Plan, PlanError, parse_reply
from upp.clean.planners import Planner, PlannerInput

log = logging.getLogger(__name__)

SYSTEM_PROMPT = """You plan a table-cleaning task for a robot arm with a parallel-jaw gripper.
The image shows a table seen by a fixed camera. Every block on the table must go into the container.
1. Find every block; give each an id (0, 1, ...) and the pixel point of its centre.
2. Plan with two operations:
   - {"op": "group", "targets": [a, b]}: push block a next to block b, aligned, so that one grasp takes both;
   - {"op": "grasp", "target": a}: pick block a (and whatever was grouped with it) into the container.
   Group near, similarly oriented pairs; grasp the others alone. Every block must be grasped once.
Answer with one JSON object only, in this format:
{"reasoning": "short, first", "objects": [{"id": 0, "point": [x, y]}], "plan": [...], "done": false}
Points are %s. Give "done": true and an empty plan only when the table is clear."""


class VLMError(RuntimeError):
    """The VLM gave no valid plan within its tries (the message lists each failure)."""


@dataclass(frozen=True)
class VLMConfig:
    """Where and how to ask. Empty fields are read from ``UPP_VLM_BASE_URL``, ``UPP_VLM_MODEL`` and
    ``UPP_VLM_API_KEY`` (the key may stay empty for local servers).

    ``point_format``: ``pixel`` (points in image pixels) or ``relative1000`` (0-1000 of the image,
    as Qwen-VL models answer). ``structured_output``: send the JSON schema as ``response_format``.
    """

    base_url: str = ""
    model: str = ""
    api_key: str = ""
    timeout_s: float = 60.0
    max_retries: int = 2
    temperature: float = 0.0
    max_tokens: int = 1024
    point_format: str = "pixel"
    structured_output: bool = True

    def resolved(self) -> VLMConfig:
        """This config with the empty fields taken from the environment."""
        env = os.environ
        return VLMConfig(
            base_url=self.base_url or env.get("UPP_VLM_BASE_URL", ""),
            model=self.model or env.get("UPP_VLM_MODEL", ""),
            api_key=self.api_key or env.get("UPP_VLM_API_KEY", ""),
            timeout_s=self.timeout_s,
            max_retries=self.max_retries,
            temperature=self.temperature,
            max_tokens=self.max_tokens,
            point_format=self.point_format,
            structured_output=self.structured_output,
        )

    def __post_init__(self) -> None:
        if not (isinstance(self.timeout_s, int | float) and self.timeout_s > 0):
            raise ValueError(f"vlm.timeout_s must be a positive number of seconds, got {self.timeout_s!r}")
        if (
            isinstance(self.max_retries, bool)
            or not isinstance(self.max_retries, int)
            or self.max_retries < 0
        ):
            raise ValueError(f"vlm.max_retries must be an integer >= 0, got {self.max_retries!r}")
        if self.point_format not in ("pixel", "relative1000"):
            raise ValueError(f"vlm.point_format must be 'pixel' or 'relative1000', got {self.point_format!r}")


def image_data_url(image: np.ndarray) -> str:
    """A ``data:image/png;base64,...`` URL of an RGB uint8 image."""
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("could not encode the table image as PNG")
    return "data:image/png;base64," + base64.b64encode(png.tobytes()).decode("ascii")


@dataclass
class VLMPlanner:
    """Plans with a model on an OpenAI-compatible server; see the module docstring."""

    config: VLMConfig
    fallback: Planner | None = None
    name: str = "vlm"
    last_errors: list[str] = field(default_factory=list)
    calls: int = 0

    def __post_init__(self) -> None:
        self.config = self.config.resolved()
        if not self.config.base_url:
            raise ValueError("the vlm planner needs a server: set vlm.base_url or UPP_VLM_BASE_URL")
        if not self.config.model:
            raise ValueError("the vlm planner needs a model name: set vlm.model or UPP_VLM_MODEL")
        self._structured = self.config.structured_output

    # ------------------------------------------------------------------------------ requests
    def _messages(self, inp: PlannerInput) -> list[dict[str, Any]]:
        w, h = inp.context.image_size
        units = (
            f"integer pixels [x, y] of the {w}x{h} image"
            if self.config.point_format == "pixel"
            else ("[x, y] in 0-1000 relative image coordinates")
        )
        return [
            {"role": "system", "content": SYSTEM_PROMPT % units},
            {
                "role": "user",
                "content": [
                    {"type": "text", "text": "Plan the cleaning of this table."},
                    {"type": "image_url", "image_url": {"url": image_data_url(inp.image)}},
                ],
            },
        ]

    def _post(self, messages: list[dict[str, Any]]) -> str:
        """One chat-completions request; the reply's text. Raises urllib / socket errors."""
        cfg = self.config
        body: dict[str, Any] = {
            "model": cfg.model,
            "messages": messages,
            "temperature": cfg.temperature,
            "max_tokens": cfg.max_tokens,
        }
        if self._structured:
            body["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": "cleaning_plan", "schema": PLAN_SCHEMA, "strict": True},
            }
        headers = {"Content-Type": "application/json"}
        if cfg.api_key:
            headers["Authorization"] = f"Bearer {cfg.api_key}"
        url = cfg.base_url.rstrip("/") + "/chat/completions"
        req = urllib.request.Request(url, json.dumps(body).encode(), headers, method="POST")
        self.calls += 1
        with urllib.request.urlopen(req, timeout=cfg.timeout_s) as resp:
            reply = json.loads(resp.read().decode("utf-8"))
        try:
            return reply["choices"][0]["message"]["content"]
        except (KeyError, IndexError, TypeError) as err:
            raise PlanError(
                f"the server's reply has no choices[0].message.content: {json.dumps(reply)[:200]}"
            ) from err

    def plan(self, inp: PlannerInput) -> Plan:
        """A validated plan from the model, retrying with the error fed back; else the fallback's."""
        cfg = self.config
        messages = self._messages(inp)
        errors: list[str] = []
        for attempt in range(cfg.max_retries + 1):
            t0 = time.monotonic()
            try:
                text = self._post(messages)
            except urllib.error.HTTPError as err:
                detail = err.read().decode("utf-8", "replace")[:300]
                if err.code == 400 and self._structured and "response_format" in detail:
                    self._structured = False  # the server has no structured output: parse text instead
                    errors.append(f"try {attempt + 1}: the server refused response_format; asking without it")
                    continue
                errors.append(f"try {attempt + 1}: HTTP {err.code} from {cfg.base_url}: {detail}")
                continue
            except TimeoutError:
                errors.append(f"try {attempt + 1}: no reply within timeout_s={cfg.timeout_s}")
                continue
            except urllib.error.URLError as err:
                if isinstance(err.reason, TimeoutError):
                    errors.append(f"try {attempt + 1}: no reply within timeout_s={cfg.timeout_s}")
                else:
                    errors.append(f"try {attempt + 1}: cannot reach {cfg.base_url}: {err.reason}")
                continue
            except PlanError as err:
                errors.append(f"try {attempt + 1}: {err}")
                continue
            try:
                plan = parse_reply(text, inp.context, self.name)
            except PlanError as err:
                errors.append(f"try {attempt + 1}: invalid plan: {err}")
                messages = [
                    *messages,
                    {"role": "assistant", "content": text},
                    {
                        "role": "user",
                        "content": f"That reply is invalid: {err}. Answer again with the corrected JSON object only.",
                    },
                ]
                continue
            log.info(
                "vlm plan in %.1f s after %d tries: %s", time.monotonic() - t0, attempt + 1, plan.describe()
            )
            self.last_errors = errors
            return plan
        self.last_errors = errors
        if self.fallback is None:
            raise VLMError("the VLM gave no valid plan:\n  " + "\n  ".join(errors))
        log.warning("vlm planner failed (%s); falling back to %s", "; ".join(errors), self.fallback.name)
        plan = self.fallback.plan(inp)
        return Plan(plan.objects, plan.steps, plan.reasoning, f"{self.name}(fallback: {plan.source})")
