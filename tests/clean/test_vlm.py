"""The VLM client against a local fake OpenAI-compatible server started in the test process."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from upp.clean.plan import PlanContext
from upp.clean.planners import Detection, OraclePlanner, PlannerInput
from upp.clean.vlm import VLMConfig, VLMError, VLMPlanner

GOOD = {
    "reasoning": "two blocks",
    "objects": [{"id": 0, "point": [40, 120]}, {"id": 1, "point": [100, 120]}],
    "plan": [{"op": "grasp", "target": 0}, {"op": "grasp", "target": 1}],
    "done": False,
}


class FakeServer:
    """Answers /v1/chat/completions from a script of (content, delay_s, status) replies and
    records every request body."""

    def __init__(self) -> None:
        self.script: list[tuple[str, float, int]] = []
        self.requests: list[dict] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                server.requests.append({"path": self.path, "auth": self.headers.get("Authorization"), **body})
                content, delay, status = (
                    server.script.pop(0) if server.script else (json.dumps(GOOD), 0.0, 200)
                )
                time.sleep(delay)
                payload = (
                    content.encode()
                    if status != 200
                    else json.dumps(
                        {"choices": [{"message": {"role": "assistant", "content": content}}]}
                    ).encode()
                )
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(payload)))
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client timed out and left

            def log_message(self, *args) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.02,), daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture()
def server() -> Iterator[FakeServer]:
    s = FakeServer()
    yield s
    s.close()


def _input() -> PlannerInput:
    seg = np.full((240, 320), -1, np.int16)
    seg[100:140, 20:60] = 0
    seg[100:140, 80:120] = 1
    dets = [Detection(0, (40.0, 120.0), (0.30, 0.0, 0.0)), Detection(1, (100.0, 120.0), (0.30, 0.15, 1.5))]
    return PlannerInput(np.full((240, 320, 3), 90, np.uint8), seg, dets, PlanContext((320, 240), n_objects=2))


def _planner(server: FakeServer, **kw) -> VLMPlanner:
    fallback = kw.pop("fallback", None)
    return VLMPlanner(VLMConfig(base_url=server.url, model="fake-vl", api_key="k", **kw), fallback=fallback)


def test_a_good_reply_gives_the_plan_with_the_image_inline_and_structured_output(server: FakeServer) -> None:
    plan = _planner(server).plan(_input())
    assert plan.source == "vlm" and [str(s) for s in plan.steps] == ["Grasp(0)", "Grasp(1)"]
    req = server.requests[0]
    assert req["path"] == "/v1/chat/completions" and req["model"] == "fake-vl" and req["auth"] == "Bearer k"
    image = req["messages"][1]["content"][1]["image_url"]["url"]
    assert image.startswith("data:image/png;base64,") and len(image) > 100
    assert req["response_format"]["type"] == "json_schema"
    assert req["response_format"]["json_schema"]["schema"]["additionalProperties"] is False


def test_a_fenced_reply_parses(server: FakeServer) -> None:
    server.script = [(f"Here is the plan:\n```json\n{json.dumps(GOOD)}\n```", 0.0, 200)]
    assert len(_planner(server).plan(_input()).steps) == 2


def test_malformed_replies_are_retried_with_the_error_fed_back(server: FakeServer) -> None:
    out_of_image = {**GOOD, "objects": [{"id": 0, "point": [40, 120]}, {"id": 1, "point": [900, 120]}]}
    server.script = [("not json at all", 0.0, 200), (json.dumps(out_of_image), 0.0, 200)]
    planner = _planner(server, max_retries=2)
    plan = planner.plan(_input())
    assert plan.source == "vlm" and len(server.requests) == 3
    assert "no valid JSON" in planner.last_errors[0] and "outside the 320x240 image" in planner.last_errors[1]
    feedback = server.requests[2]["messages"][-1]["content"]
    assert "outside the 320x240 image" in feedback  # the last error went back to the model
    assert server.requests[2]["messages"][-2] == {"role": "assistant", "content": json.dumps(out_of_image)}


def test_a_slow_reply_times_out_and_the_next_try_succeeds(server: FakeServer) -> None:
    server.script = [(json.dumps(GOOD), 1.5, 200)]
    planner = _planner(server, timeout_s=0.3, max_retries=1)
    t0 = time.monotonic()
    plan = planner.plan(_input())
    assert time.monotonic() - t0 < 1.4  # it did not wait for the slow reply
    assert len(plan.steps) == 2 and "timeout_s=0.3" in planner.last_errors[0]


def test_when_every_try_fails_the_fallback_plans_and_says_so(server: FakeServer) -> None:
    server.script = [("{}", 0.0, 200)] * 3
    planner = _planner(server, max_retries=2, fallback=OraclePlanner())
    plan = planner.plan(_input())
    assert plan.source == "vlm(fallback: oracle)" and len(server.requests) == 3
    assert len(planner.last_errors) == 3 and all("missing" in e for e in planner.last_errors)


def test_without_a_fallback_the_error_names_every_failure(server: FakeServer) -> None:
    server.script = [("{}", 0.0, 200), ("oops", 0.0, 500)]
    with pytest.raises(VLMError, match=r"(?s)try 1: invalid plan.*missing.*try 2: HTTP 500"):
        _planner(server, max_retries=1).plan(_input())


def test_a_server_without_structured_output_is_asked_again_without_it(server: FakeServer) -> None:
    server.script = [('{"error": "response_format is not supported"}', 0.0, 400)]
    plan = _planner(server, max_retries=1).plan(_input())
    assert len(plan.steps) == 2
    assert "response_format" in server.requests[0] and "response_format" not in server.requests[1]


def test_an_unreachable_server_and_a_missing_configuration_are_clear(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("UPP_VLM_BASE_URL", "UPP_VLM_MODEL", "UPP_VLM_API_KEY"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(ValueError, match="UPP_VLM_BASE_URL"):
        VLMPlanner(VLMConfig(model="m"))
    monkeypatch.setenv("UPP_VLM_BASE_URL", "http://127.0.0.1:9/v1")  # the discard port: nothing listens
    monkeypatch.setenv("UPP_VLM_MODEL", "env-model")
    planner = VLMPlanner(VLMConfig(max_retries=0, timeout_s=2), fallback=OraclePlanner())
    assert planner.config.model == "env-model"
    assert planner.plan(_input()).source == "vlm(fallback: oracle)"
    assert "cannot reach" in planner.last_errors[0]
    with pytest.raises(ValueError, match="max_retries"):
        VLMConfig(max_retries=-1)
