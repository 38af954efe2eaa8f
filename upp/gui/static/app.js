// The prompt page: sends the operator's commands over the websocket, shows what the worker sends.
// Frames arrive as binary messages [camera tag, format tag, JPEG/PNG bytes] (upp/gui/display.py);
// the prompt is drawn by the server with upp.viz, so the image shows exactly what upp draws.
"use strict";

const $ = (id) => document.getElementById(id);
const TABLE = 0, PNG = 1;
const ERROR_LABELS = {
  distance_m: ["distance to goal", "displacement_eps_m", "<"],
  pair_distance_m: ["pair distance", "grouping_eps_m", "<"],
  angle_diff_rad: ["angle difference", "grouping_delta_rad", "<"],
  clearance_m: ["separation (centres)", "singulation_r_m", ">"],
  min_gap_m: ["gap (footprints)", null, ""],
};
let ws = null, state = null, myId = null, frameTimes = [], frameCount = 0, run = null;

function send(msg) {
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg));
  else say("error", "not connected to the server");
}

function say(kind, text) {
  const m = $("message");
  m.className = kind;
  m.textContent = text;
  const li = document.createElement("li");
  li.className = kind;
  li.textContent = `${new Date().toLocaleTimeString()} ${text}`;
  $("log").prepend(li);
}

function showFrame(buf) {
  const bytes = new Uint8Array(buf);
  const img = bytes[0] === TABLE ? $("table") : $("wrist");
  const blob = new Blob([bytes.subarray(2)], { type: bytes[1] === PNG ? "image/png" : "image/jpeg" });
  // The previous image's URL is revoked once the new one shows (never while it may be read).
  const url = URL.createObjectURL(blob);
  img.urls = [...(img.urls || []), url];
  img.onload = () => { img.urls = img.urls.filter((u) => u === img.src || (URL.revokeObjectURL(u), false)); };
  img.src = url;
  if (bytes[0] !== TABLE) return;
  const now = performance.now();
  frameCount += 1;
  if (run) { run.first = run.first ?? now; run.last = now; run.frames += 1; }
  frameTimes.push(now);
  while (frameTimes.length && now - frameTimes[0] > 2000) frameTimes.shift();
  const span = (frameTimes[frameTimes.length - 1] - frameTimes[0]) / 1000;
  const fps = frameTimes.length > 1 && span > 0 ? (frameTimes.length - 1) / span : 0;
  $("fps").textContent = `${fps.toFixed(1)} fps`;
  $("fps").dataset.fps = fps.toFixed(2);
  $("frames").textContent = `${frameCount} frames`;
  $("frames").dataset.count = frameCount;
}

function fmtPoint(p) { return `(${p[0].toFixed(1)}, ${p[1].toFixed(1)})`; }

function applyState(s) {
  myId = s.you ?? myId;  // broadcasts carry no id; the page's own hello reply does
  state = s;
  const phase = $("phase");
  phase.textContent = s.phase;
  phase.className = `badge ${s.phase}`;
  const d = s.draft;
  const table = $("table");
  if (table.width !== d.display_size[0] || table.height !== d.display_size[1]) {
    table.width = d.display_size[0];
    table.height = d.display_size[1];
    $("wrist").width = Math.round(d.display_size[0] / 2);
    $("wrist").height = Math.round(d.display_size[1] / 2);
  }
  const tasks = $("tasks");
  if (!tasks.childElementCount) {
    for (const t of s.tasks) {
      const label = document.createElement("label");
      label.innerHTML = `<input type="radio" name="task" id="task-${t}" value="${t}"> ${t}`;
      tasks.append(label);
      label.querySelector("input").addEventListener("change", () => send({ type: "task", task: t }));
    }
  }
  $(`task-${d.task}`).checked = true;
  const names = ["u1", "u2"];
  $("points").innerHTML = names.map((n, i) =>
    `<div><span class="${n}">${n}</span> ${d.points[i] ? fmtPoint(d.points[i]) : "–"} · ${d.roles[i]}</div>`).join("");
  fillSelect($("preset"), s.presets, s.preset);
  if (document.activeElement !== $("seed")) $("seed").value = s.seed;
  const shipped = s.shipped;
  fillSelect($("policy-select"), ["", ...shipped], s.policy && shipped.includes(s.policy.name) ? s.policy.name : "");
  if (s.policy) {
    const p = s.policy;
    $("policy-info").textContent =
      `${p.name}: ${p.conditioning}, CFG ${p.cfg_scale}, T_exec ${p.t_exec} of ${p.horizon}, ` +
      `${p.image_size[0]}x${p.image_size[1]} px, sha256 ${String(p.sha256).slice(0, 12)}…`;
    setDefault($("cfg-scale"), s.run.cfg_scale ?? p.cfg_scale);
    setDefault($("t-exec"), s.run.t_exec ?? p.t_exec);
    $("t-exec").max = p.horizon;
  } else {
    $("policy-info").textContent = "no policy loaded";
  }
  setDefault($("max-steps"), s.run.max_steps ?? "");
  setDefault($("speed"), s.run.speed);
  const active = s.phase === "running" || s.phase === "paused";
  const locked = active && s.owner !== null && s.owner !== myId;
  for (const id of ["undo", "clear", "reset", "load-policy", "run"]) $(id).disabled = active;
  for (const id of ["pause", "stop"]) $(id).disabled = !active || locked;
  $("pause").textContent = s.phase === "paused" ? "Resume" : "Pause";
  if (s.last_outcome && !$("outcome").dataset.outcome) showOutcome(s.last_outcome);
}

function setDefault(input, value) {
  // Fill an input the operator has not touched (the server's value is the default).
  if (input.dataset.touched || document.activeElement === input) return;
  input.value = value === null || value === undefined ? "" : value;
}

function fillSelect(select, options, value) {
  if (select.options.length !== options.length) {
    select.innerHTML = "";
    for (const o of options) select.append(new Option(o || "(path below)", o));
  }
  if (document.activeElement !== select) select.value = value;
}

function showErrors(errors) {
  const th = (state && state.thresholds) || {};
  const rows = Object.entries(errors).map(([k, v]) => {
    const [label, thKey, op] = ERROR_LABELS[k] || [k, null, ""];
    const angle = k.endsWith("_rad");
    const show = (x) => (x === null ? "∞" : angle ? `${(x * 180 / Math.PI).toFixed(1)}°` : `${(x * 100).toFixed(1)} cm`);
    const limit = thKey && th[thKey] !== undefined ? th[thKey] : null;
    const met = limit !== null && v !== null && (op === "<" ? v < limit : v > limit);
    const goal = limit !== null ? ` (goal ${op} ${show(limit)})` : "";
    return `<tr data-key="${k}" data-value="${v}"><td>${label}</td><td class="${met ? "met" : ""}">${show(v)}</td><td>${goal}</td></tr>`;
  });
  $("errors").tBodies[0].innerHTML = rows.join("");
}

function showOutcome(o) {
  const el = $("outcome");
  el.className = o.outcome;
  el.dataset.outcome = o.outcome;
  el.textContent = `run ${o.run}: ${o.outcome} — ${o.detail}`;
  showErrors(o.errors);
  const links = Object.entries(o.downloads).map(([k, url]) => `<a id="dl-${k}" href="${url}" download>${k}</a>`);
  $("downloads").innerHTML = links.length ? `download: ${links.join("")}` : "";
}

function handle(msg) {
  switch (msg.type) {
    case "state": applyState(msg); break;
    case "error": say("error", msg.message); break;
    case "notice": say("notice", msg.message); break;
    case "phase": if (state) applyState({ ...state, phase: msg.phase }); break;
    case "started": {
      run = { frames: 0, first: null, last: null };
      $("outcome").textContent = ""; $("outcome").className = ""; $("outcome").dataset.outcome = "";
      $("downloads").innerHTML = ""; $("run-fps").textContent = "";
      const p = msg.prompt;
      $("env-prompt").dataset.prompt = JSON.stringify(p);
      $("env-prompt").textContent =
        `the policy got: ${p.task} u1 ${fmtPoint(p.u1)} u2 ${fmtPoint(p.u2)} on its ${p.image_size[0]}x${p.image_size[1]} image`;
      say("notice", `run ${msg.run} started (CFG ${msg.cfg_scale}, T_exec ${msg.t_exec})`);
      break;
    }
    case "progress":
      $("tick").textContent = `tick ${msg.tick} / ${msg.max_ticks}`;
      $("tick").dataset.tick = msg.tick;
      showErrors(msg.errors);
      break;
    case "outcome":
      showOutcome(msg);
      if (run && run.frames > 1) {
        // Frames per second between the run's first and last table frame on this page.
        const s = (run.last - run.first) / 1000, fps = (run.frames - 1) / s;
        $("run-fps").dataset.fps = fps.toFixed(2);
        $("run-fps").textContent = `${run.frames} table frames in ${s.toFixed(1)} s: ${fps.toFixed(1)} fps on this page`;
      }
      run = null;
      say(msg.outcome === "success" ? "notice" : "error", $("outcome").textContent);
      break;
    default: say("error", `unknown message from the server: ${msg.type}`);
  }
}

function connect() {
  ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  ws.onmessage = (ev) => (ev.data instanceof ArrayBuffer ? showFrame(ev.data) : handle(JSON.parse(ev.data)));
  ws.onclose = () => { $("phase").textContent = "disconnected"; $("phase").className = "badge"; say("error", "the server closed the connection"); };
}

$("stage").addEventListener("click", (e) => {
  // Displayed-image pixels, (0, 0) the image's top-left corner; a click on the frame around the
  // image lies outside it and is refused by the server with a message.
  const img = $("table"), r = img.getBoundingClientRect();
  const x = (e.clientX - r.left) * (img.width / r.width), y = (e.clientY - r.top) * (img.height / r.height);
  send({ type: "click", x, y, display_size: [img.width, img.height] });
});
$("undo").onclick = () => send({ type: "undo" });
$("clear").onclick = () => send({ type: "clear" });
$("reset").onclick = () => send({ type: "reset", preset: $("preset").value, seed: Number($("seed").value) });
$("load-policy").onclick = () => {
  const path = $("policy-path").value.trim();
  send({ type: "policy", policy: path || $("policy-select").value });
};
for (const id of ["cfg-scale", "t-exec", "max-steps", "speed"]) $(id).addEventListener("input", () => { $(id).dataset.touched = "1"; });
const num = (id) => ($(id).value === "" ? null : Number($(id).value));
$("run").onclick = () => send({ type: "run", cfg_scale: num("cfg-scale"), t_exec: num("t-exec"), max_steps: num("max-steps"), speed: num("speed") });
$("pause").onclick = () => send({ type: state && state.phase === "paused" ? "resume" : "pause" });
$("stop").onclick = () => send({ type: "stop" });
connect();
