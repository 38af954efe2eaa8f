"""Ship a trained policy inside the package: ``upp/weights/<name>/`` (see :mod:`upp.weights`).

    python scripts/ship_policy.py --checkpoint RUN/checkpoints/last.ckpt --name NAME \\
        --eval-json EVAL_DIR/eval_table1.json [--command "upp-train ..."] [--notes NOTES.md]

writes, from a ``upp-train`` checkpoint and its ``upp-eval`` JSON:

- ``policy.ckpt``: weights-only, the EMA weights and the run config (no optimizer, loop or RNG
  state), checked to load through :func:`upp.checkpoint.load_policy` and to give the same chunk as
  the full checkpoint;
- ``policy.pt``: its TorchScript export (:func:`upp.export.export_from_config`, with its parity check);
- ``golden.json``: both files' sha256 and size, the first chunk for documented inputs (the inputs
  themselves where small), the recorded evaluation with Wilson intervals, and the outcome of a few
  fixed episodes that the script ran with the shipped checkpoint and export under the native CPU
  kernels and ``ATEN_CPU_CAPABILITY=default`` and ``=avx2``, keeping only episodes whose outcome
  (success, length) agreed on all of them and with the evaluation's record;
- ``MODEL_CARD.md``: data (root, episode counts), steps, commits, the training command (the run's
  Hydra overrides unless ``--command``), the evaluation figures, the files and their sizes.

Everything is made in a staging folder first; a file over 10 MB (``upp.weights.MAX_FILE_BYTES``) or
a failed check stops the script there, leaving the shipped folder as it was. The files then move
into place one atomic rename at a time, ``golden.json`` last.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import torch

REPO_ROOT = Path(__file__).resolve().parent.parent
CAPABILITIES = ("default", "avx2")
"""Forced kernel paths the fixed episodes must agree under, besides the native one."""


# ----------------------------------------------------------------------------- pieces
def slim_checkpoint(ckpt: dict[str, Any], source: Path, source_sha256: str, name: str) -> dict[str, Any]:
    """The weights-only shipped checkpoint: EMA weights under ``ema.module.``, config, description."""
    prefix = "ema.module."
    state = {
        k: v.detach().clone().contiguous() for k, v in ckpt["state_dict"].items() if k.startswith(prefix)
    }
    if not state:
        raise SystemExit(f"ship_policy: {source} has no EMA weights ({prefix}*); ship a run trained with EMA")
    return {
        "state_dict": state,
        "upp_config": ckpt["upp_config"],
        "upp_policy": ckpt.get("upp_policy", {}),
        "global_step": int(ckpt.get("global_step", -1)),
        "epoch": int(ckpt.get("epoch", -1)),
        "pytorch-lightning_version": ckpt.get("pytorch-lightning_version"),
        "upp_shipped": {
            "name": name,
            "weights": "ema",
            "source_file": str(source),
            "source_sha256": source_sha256,
        },
    }


def first_chunk_record(policy: Any, exported_file: Path) -> dict[str, Any]:
    """The first chunk of the eager policy for ``example_batch(policy, 1, seed=0)`` and noise
    ``randn(1, T_pred, 7)`` from seed 0; the inputs stored by value (float ones, and any small one)
    or by the sha256 of their bytes (images, rebuilt from the recipe); checked against the export."""
    import hashlib

    from upp.export import check_parity, example_batch, load_exported

    batch = example_batch(policy, batch_size=1, seed=0)
    noise = torch.randn(1, policy.horizon, 7, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        chunk = policy.predict_chunk(batch, noise)
    err = check_parity(policy, load_exported(exported_file)[0], batch, noise, rtol=1e-4)
    inputs = {}
    for k, v in batch.items():
        if v.is_floating_point() or v.numel() <= 4096:
            inputs[k] = {"dtype": str(v.dtype), "shape": list(v.shape), "values": v.flatten().tolist()}
        else:
            digest = hashlib.sha256(v.contiguous().numpy().tobytes()).hexdigest()
            inputs[k] = {"dtype": str(v.dtype), "shape": list(v.shape), "sha256": digest}
    return {
        "recipe": (
            "inputs: upp.export.example_batch(policy, batch_size=1, seed=0) (stored below by value, or by "
            "the sha256 of their bytes); noise: torch.randn(1, T_pred, 7, generator="
            "torch.Generator().manual_seed(0)) (stored by value); chunk = policy.predict_chunk(inputs, noise), "
            "the eager policy of policy.ckpt, one thread"
        ),
        "inputs": inputs,
        "noise": {"shape": list(noise.shape), "values": noise.flatten().tolist()},
        "chunk": {"shape": list(chunk.shape), "values": chunk.flatten().tolist()},
        "export_max_abs_diff": err,
    }


def evaluation_record(eval_json: dict[str, Any], eval_path: Path) -> dict[str, Any]:
    """The evaluation's figures per task: successes / episodes, rate, Wilson 95 % interval, mean length."""
    from upp.eval.metrics import wilson_interval

    if not eval_json.get("complete", False):
        raise SystemExit(f"ship_policy: {eval_path} is an incomplete evaluation (complete: false)")
    tasks = {}
    sizes = set()
    for task, s in eval_json["summary"].items():
        rate = wilson_interval(int(s["successes"]), int(s["episodes"]))
        sizes.add(rate.n)
        tasks[task] = {
            "successes": rate.successes,
            "episodes": rate.n,
            "rate": rate.value,
            "ci95": [rate.low, rate.high],
            "mean_length": s.get("mean_length"),
            "errored": s.get("errored", 0),
        }
    return {
        "suite": eval_json["suite"],
        "prompt_kind": eval_json.get("prompt_kind"),
        "noise_seed": eval_json.get("noise_seed"),
        "env_version": eval_json.get("env_version"),
        "episodes_per_task": sizes.pop() if len(sizes) == 1 else sorted(sizes),
        "evaluated_sha256": eval_json.get("policy", {}).get("file_sha256"),
        "cfg_scale": eval_json.get("policy", {}).get("cfg_scale"),
        "num_inference_steps": eval_json.get("policy", {}).get("num_inference_steps"),
        "guard_counts": eval_json.get("guard", {}).get("counts"),
        "tasks": tasks,
    }


def candidate_episodes(eval_json: dict[str, Any], per_task: int) -> list[dict[str, Any]]:
    """The ``per_task`` shortest successful episodes of every task in the evaluation (short
    episodes leave float32 rounding the fewest ticks to grow into another outcome)."""
    out = []
    for task in eval_json["summary"]:
        done = [e for e in eval_json["episodes"] if (e.get("group") or e["task"]) == task and e["success"]]
        done.sort(key=lambda e: (int(e["length"]), int(e["seed"])))
        out += done[:per_task]
    return [_episode_key(e) | {"success": bool(e["success"]), "length": int(e["length"])} for e in out]


def _episode_key(e: dict[str, Any]) -> dict[str, Any]:
    return {
        "setting": e["setting"],
        "seed": int(e["seed"]),
        "prompt_kind": e.get("prompt_kind", "human"),
        "group": e.get("group") or e["task"],
    }


def run_episodes_here(
    policy_file: str, episodes: list[dict[str, Any]], noise_seed: int
) -> list[dict[str, Any]]:
    """Run ``episodes`` one at a time in this process (one env, default env and guard settings, as
    upp-eval at ``noise_seed``); (success, length) of each."""
    from upp.eval.episodes import EpisodeSpec
    from upp.eval.run import env_config_for, rollout_suite
    from upp.runtime.guard import GuardConfig
    from upp.runtime.loading import load_policy_file
    from upp.sim.config import EnvConfig

    torch.set_num_threads(1)
    policy = load_policy_file(policy_file)
    env_config = env_config_for(EnvConfig(), policy.image_hw)
    specs = [EpisodeSpec(e["setting"], e["seed"], e["prompt_kind"], group=e["group"]) for e in episodes]
    _, records = rollout_suite(
        policy, env_config, specs, 1, progress=False, noise_seed=noise_seed, guard=GuardConfig()
    )
    return [{"success": bool(r["success"]), "length": int(r["length"])} for r in records]


def run_episodes_under(
    capability: str | None, policy_file: Path, episodes: list[dict[str, Any]], noise_seed: int
) -> list[dict[str, Any]]:
    """:func:`run_episodes_here` in a fresh process with ``ATEN_CPU_CAPABILITY=capability`` (None: native)."""
    env = {k: v for k, v in os.environ.items() if k != "ATEN_CPU_CAPABILITY"}
    if capability is not None:
        env["ATEN_CPU_CAPABILITY"] = capability
    env.setdefault("MUJOCO_GL", "egl")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    request = json.dumps({"policy": str(policy_file), "episodes": episodes, "noise_seed": noise_seed})
    res = subprocess.run(
        [sys.executable, __file__, "--run-episodes", request], env=env, capture_output=True, text=True
    )
    if res.returncode != 0:
        raise SystemExit(
            f"ship_policy: the episodes under {capability or 'native'} failed:\n{res.stderr[-3000:]}"
        )
    return json.loads(res.stdout.strip().splitlines()[-1])


def robust_episodes(
    files: dict[str, Path], candidates: list[dict[str, Any]], noise_seed: int, wanted: int
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The candidates whose outcome is the same for both files under every kernel path and equals
    the evaluation's record; up to ``wanted`` of them, one per task first. Returns (chosen, log)."""
    runs: dict[str, list[dict[str, Any]]] = {}
    for label, file in files.items():
        for cap in (None, *CAPABILITIES):
            key = f"{label}/{cap or 'native'}"
            print(f"ship_policy: {len(candidates)} candidate episodes, {key} ...", flush=True)
            runs[key] = run_episodes_under(cap, file, candidates, noise_seed)
    agreed = []
    for i, c in enumerate(candidates):
        recorded = {"success": c["success"], "length": c["length"]}
        outcomes = {key: run[i] for key, run in runs.items()}
        c["runs"] = outcomes
        if all(o == recorded for o in outcomes.values()):
            agreed.append(c)
    chosen: list[dict[str, Any]] = []
    for group in dict.fromkeys(c["group"] for c in agreed):  # one per task, shortest first
        chosen.append(next(c for c in agreed if c["group"] == group))
    chosen += [c for c in agreed if c not in chosen]
    log = {
        "candidates": [
            {
                **_episode_key(c),
                "recorded": {"success": c["success"], "length": c["length"]},
                "runs": c["runs"],
            }
            for c in candidates
        ]
    }
    return chosen[:wanted], log


def dataset_summary(roots: list[str]) -> list[dict[str, Any]]:
    """Episodes, frames and per-skill counts of each training root (when it is on this machine)."""
    out = []
    for root in roots:
        entry: dict[str, Any] = {"root": root}
        try:
            from upp.data.reader import LeRobotReader

            reader = LeRobotReader(root)
            entry |= {
                "episodes": reader.num_episodes,
                "frames": reader.num_frames,
                "fps": reader.fps,
                "tasks": dict(sorted(reader.task_counts().items())),
                "fingerprint": reader.fingerprint(),
            }
        except Exception as err:  # the card says the counts are unknown rather than failing
            entry["unavailable"] = f"{type(err).__name__}: {err}"
        out.append(entry)
    return out


def git_commit(repo: Path) -> str:
    try:
        head = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return head + (" (with uncommitted changes)" if dirty else "")


def cpu_description() -> str:
    """The CPU the golden record was made on, and its widest vector extension."""
    import platform

    text = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").is_file() else ""
    model = re.search(r"^model name\s*:\s*(.+)$", text, re.M)
    flag_line = re.search(r"^flags\s*:\s*(.+)$", text, re.M)
    flags = set(flag_line.group(1).split()) if flag_line else set()
    widest = next((f for f in ("amx_tile", "avx512f", "avx2") if f in flags), None)
    native = {"amx_tile": "AMX/AVX-512", "avx512f": "AVX-512", "avx2": "AVX2: native is the avx2 path"}
    name = model.group(1).strip() if model else platform.processor() or platform.machine()
    return f"recorded on {name}" + (f", {native[widest]}" if widest else "")


def training_command(run_dir: Path | None) -> str | None:
    """``upp-train`` plus the run's Hydra overrides (``.hydra/overrides.yaml``), or None."""
    if run_dir is None or not (run_dir / ".hydra" / "overrides.yaml").is_file():
        return None
    from omegaconf import OmegaConf

    overrides = OmegaConf.to_container(OmegaConf.load(run_dir / ".hydra" / "overrides.yaml"))
    return " ".join(["upp-train", *(shlex.quote(str(o)) for o in overrides)])


# ----------------------------------------------------------------------------- the card
def _pct(x: float) -> str:
    return f"{100 * x:.0f}"


def model_card(g: dict[str, Any], notes: str) -> str:
    ev, tr, files = g["evaluation"], g["training"], g["files"]
    p = g["policy"]
    lines = [f"# {g['name']}: {g['summary']}", ""]
    if notes.strip():
        lines += [notes.strip(), ""]
    lines += [
        "## Load it",
        "",
        "```bash",
        f"upp-eval checkpoint={g['name']}        # policy.ckpt: the eager policy, weights-only",
        f"upp-eval checkpoint={g['name']}.pt     # policy.pt: its TorchScript export (a program: check its sha256)",
        f"python scripts/deploy_exported.py {g['name']}.pt --setting table1/displacement --seed 0",
        "```",
        "",
        f"`upp.runtime.loading.load_policy_file({g['name']!r})` and `takeover.checkpoint={g['name']}` take the "
        "name too; an existing path of that name wins over it.",
        "",
        "## Model",
        "",
        f"- preset `experiment={tr['preset']}`: encoder {p.get('encoder')}, {p.get('conditioning')} conditioning, "
        f"{p.get('objective')} with K={p.get('num_inference_steps')} steps, CFG scale {p.get('cfg_scale')}, "
        f"{p.get('parameters'):,} parameters; T_obs={tr['shape'].get('n_obs_steps')}, "
        f"T_pred={tr['shape'].get('horizon')}, T_exec={tr['shape'].get('n_action_steps')}, images "
        f"{tr['shape'].get('image_height')}x{tr['shape'].get('image_width')} (rows x columns)",
        f"- observations: {', '.join(g['observation_keys'])}; goal: {', '.join(g['goal_keys'])}",
        "",
        "## Data and training",
        "",
    ]
    for d in tr["data"]:
        if "unavailable" in d:
            lines.append(f"- data `{d['root']}`: not readable where this card was made ({d['unavailable']})")
        else:
            counts = ", ".join(f"{t} {n}" for t, n in d["tasks"].items())
            lines.append(
                f"- data `{d['root']}`: {d['episodes']} episodes ({counts}), {d['frames']:,} frames at "
                f"{d['fps']} fps; fingerprint `{d['fingerprint']}`"
            )
    lines += [
        f"- validation split: {tr['val_fraction']} of the episodes (seed {tr['seed']}); tasks: {tr['tasks']}",
        f"- {tr['global_step']:,} optimizer steps (epoch {tr['epoch']}), batch {tr['batch_size']}, "
        f"lr {tr['lr']}, seed {tr['seed']}, EMA weights shipped",
        f"- command: `{tr['command']}`",
        f"- code: {tr['commit']}",
        "",
        f"## Evaluation ({ev['suite']}, {ev['prompt_kind']} prompts, `noise_seed={ev['noise_seed']}`, "
        f"env version {ev['env_version']})",
        "",
        "| task | success % | 95 % Wilson interval | successes / episodes | mean length (ticks) |",
        "|---|---|---|---|---|",
    ]
    for task, t in ev["tasks"].items():
        lines.append(
            f"| {task} | {_pct(t['rate'])} | [{_pct(t['ci95'][0])}, {_pct(t['ci95'][1])}] | "
            f"{t['successes']} / {t['episodes']} | {t['mean_length']:.0f} |"
        )
    same = ev["evaluated_sha256"] == g["source"]["sha256"]
    lines += [
        "",
        f"Evaluated file: sha256 `{ev['evaluated_sha256']}`"
        + (
            " (the full training checkpoint this policy was cut from; `policy.ckpt` holds its EMA "
            "weights unchanged, and the fixed episodes below gave the evaluation's outcomes again "
            "with both shipped files)."
            if same
            else " (not the source checkpoint: see the notes above)."
        ),
        f"Reproduce: `upp-eval checkpoint={g['name']} eval/suite@suite={ev['suite']} "
        f"suite.episodes_per_setting={ev['episodes_per_task']} noise_seed={ev['noise_seed']}`.",
        "",
        "## Files",
        "",
        "| file | bytes | sha256 |",
        "|---|---|---|",
    ]
    for f, info in files.items():
        lines.append(f"| `{f}` | {info['bytes']:,} ({info['bytes'] / 1e6:.1f} MB) | `{info['sha256']}` |")
    eps = g["episodes"]
    lines += [
        "",
        f"Cut from `{g['source']['file']}` (sha256 `{g['source']['sha256']}`, "
        f"{g['source']['bytes'] / 1e6:.1f} MB with optimizer state) by `{g['shipped_by']['command']}` at "
        f"{g['shipped_by']['commit']} on {g['shipped_by']['date']}.",
        "",
        "## Golden record (`golden.json`, tests/test_shipped_policies.py)",
        "",
        "- the first chunk of both files for fixed inputs (`upp.export.example_batch(policy, 1, seed=0)`, "
        "noise from seed 0, both stored in `golden.json`), within a relative float32 tolerance on any CPU;",
        "- the outcome of "
        + ", ".join(
            f"`{e['setting']}` seed {e['seed']} ({'success' if e['success'] else 'failure'} in {e['length']} ticks)"
            for e in eps["records"]
        )
        + f" at `noise_seed={eps['noise_seed']}`: when recorded, the same as in the evaluation with both files, "
        "under the native kernels and under "
        + " and ".join(f"`ATEN_CPU_CAPABILITY={c}`" for c in eps["capabilities"] if c != "native")
        + f" ({g['shipped_by']['cpu']}).",
    ]
    moved = [c for c in eps["checked"]["candidates"] if any(r != c["recorded"] for r in c["runs"].values())]
    if moved:
        lines.append(
            "- candidates not kept, their outcome moved with the kernel path (a closed loop can grow float32 "
            "rounding into another outcome): "
            + "; ".join(
                f"`{c['setting']}` seed {c['seed']} (evaluation: {c['recorded']['length']} ticks; "
                + ", ".join(
                    f"{k} {'success' if r['success'] else 'failure'} in {r['length']}"
                    for k, r in c["runs"].items()
                )
                + ")"
                for c in moved
            )
        )
    lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, help="a upp-train checkpoint (full or weights-only)")
    parser.add_argument("--name", help="short name to load it by: [a-z0-9_]+ (no '.')")
    parser.add_argument("--eval-json", type=Path, help="the upp-eval JSON of this checkpoint")
    parser.add_argument("--command", help="the training command for the card (default: from --run-dir)")
    parser.add_argument(
        "--run-dir", type=Path, help="the training run dir with .hydra/ (default: the checkpoint's run dir)"
    )
    parser.add_argument("--summary", default=None, help="one line for the listing and the card's title")
    parser.add_argument("--notes", type=Path, help="Markdown inserted at the top of the card")
    parser.add_argument("--train-commit", help="the code the run was trained with (not in the checkpoint)")
    parser.add_argument("--episodes", type=int, default=3, help="fixed episodes in the golden record")
    parser.add_argument("--candidates-per-task", type=int, default=2)
    parser.add_argument("--dest", type=Path, default=REPO_ROOT / "upp" / "weights")
    parser.add_argument("--force", action="store_true", help="replace an existing shipped policy")
    parser.add_argument("--run-episodes", help=argparse.SUPPRESS)  # internal: one kernel path's run
    args = parser.parse_args(argv)

    if args.run_episodes:
        request = json.loads(args.run_episodes)
        print(json.dumps(run_episodes_here(request["policy"], request["episodes"], request["noise_seed"])))
        return 0
    for flag in ("checkpoint", "name", "eval_json"):
        if getattr(args, flag) is None:
            parser.error(f"--{flag.replace('_', '-')} is required")
    if not re.fullmatch(r"[a-z0-9_]+", args.name):
        parser.error(f"--name {args.name!r}: use [a-z0-9_]+ (it is typed as checkpoint=NAME or NAME.pt)")

    from omegaconf import OmegaConf

    from upp import keys
    from upp.checkpoint import atomic_torch_save, load_checkpoint_file, load_policy
    from upp.export import export_from_config
    from upp.fileio import atomic_write_text, file_sha256, fsync_dir
    from upp.weights import CARD_FILE, CKPT_FILE, EXPORT_FILE, GOLDEN_FILE, MAX_FILE_BYTES

    torch.set_num_threads(1)
    target = args.dest / args.name
    if (target / GOLDEN_FILE).exists() and not args.force:
        raise SystemExit(f"ship_policy: {target} already ships a policy; --force replaces it")
    source = args.checkpoint.resolve()
    source_sha = file_sha256(source)
    eval_json = json.loads(args.eval_json.read_text())
    evaluation = evaluation_record(eval_json, args.eval_json)
    if evaluation["evaluated_sha256"] != source_sha:
        print(
            f"ship_policy: note: {args.eval_json} evaluated sha256 {evaluation['evaluated_sha256']}, "
            f"not the checkpoint's {source_sha}",
            file=sys.stderr,
        )
    from upp.sim.env import ENV_VERSION

    if evaluation["env_version"] != ENV_VERSION:  # before the costly checks below
        raise SystemExit(
            f"ship_policy: the evaluation ran env version {evaluation['env_version']}, this code is {ENV_VERSION}"
        )
    run_dir = args.run_dir or (source.parent.parent if source.parent.name == "checkpoints" else None)
    command = args.command or training_command(run_dir)
    if command is None:
        raise SystemExit(
            "ship_policy: no .hydra/overrides.yaml next to the checkpoint: give --command or --run-dir"
        )

    ckpt = load_checkpoint_file(source)
    full_policy, run_cfg = load_policy(
        source
    )  # fails here on config drift (the card must say how it was converted)
    slim = slim_checkpoint(ckpt, source, source_sha, args.name)
    args.dest.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=args.dest, prefix=f".{args.name}.staging-"))
    try:
        ckpt_file, export_file = staging / CKPT_FILE, staging / EXPORT_FILE
        atomic_torch_save(slim, ckpt_file)
        policy, _ = load_policy(ckpt_file)  # the weights-only loader and the allow-list, as users load it
        for (k, a), b in zip(policy.state_dict().items(), full_policy.state_dict().values(), strict=True):
            if not torch.equal(a, b):
                raise SystemExit(f"ship_policy: the slim checkpoint's {k} differs from the source's")
        export_cfg = {"checkpoint": str(ckpt_file), "output": str(export_file), "use_ema": True}
        export_cfg |= {"cfg_scale": None, "num_inference_steps": None, "parity_rtol": 1e-5}
        exported = export_from_config(OmegaConf.create(export_cfg))
        files = {}
        for f in (ckpt_file, export_file):
            size = f.stat().st_size
            if size > MAX_FILE_BYTES:
                raise SystemExit(
                    f"ship_policy: {f.name} is {size:,} bytes ({size / 1e6:.1f} MB), over the "
                    f"{MAX_FILE_BYTES:,} bytes ({MAX_FILE_BYTES / 1e6:g} MB) a shipped file may have (they "
                    "live in git): ship a smaller model; nothing was written to the shipped folder"
                )
            files[f.name] = {"bytes": size, "sha256": file_sha256(f)}
        chunk = first_chunk_record(policy, export_file)

        candidates = candidate_episodes(eval_json, args.candidates_per_task)
        noise_seed = int(evaluation["noise_seed"] or 0)
        chosen, episode_log = robust_episodes(
            {"ckpt": ckpt_file, "pt": export_file}, candidates, noise_seed, args.episodes
        )
        if not chosen:
            raise SystemExit("ship_policy: no candidate episode kept its outcome on every kernel path")

        cfg = run_cfg
        shape = cfg["shape"]
        ship_command = " ".join(
            [
                "python scripts/ship_policy.py",
                *(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:])),
            ]
        )
        golden = {
            "name": args.name,
            "summary": args.summary or f"{cfg.get('task_name')} preset, {slim['global_step']} steps",
            "files": files,
            "policy": dict(policy.describe()),
            "observation_keys": list(policy.observation_keys),
            "goal_keys": list(policy.goal_keys),
            "export": {"parity_max_abs_err": exported["parity_max_abs_err"], "inputs": exported["inputs"]},
            "first_chunk": chunk,
            "episodes": {
                "noise_seed": noise_seed,
                "env_version": ENV_VERSION,
                "how": "upp.eval.run.rollout_suite, one env, EnvConfig() at the policy's image size, GuardConfig()",
                "capabilities": ["native", *CAPABILITIES],
                "records": [
                    {**_episode_key(c), "success": c["success"], "length": c["length"]} for c in chosen
                ],
                "checked": episode_log,
            },
            "evaluation": evaluation,
            "training": {
                "preset": cfg.get("task_name"),
                "command": command,
                "commit": args.train_commit or "not recorded in the checkpoint",
                "data": dataset_summary([cfg["data"]["root"], *cfg["data"].get("extra_roots", [])]),
                "tasks": cfg["data"].get("tasks"),
                "val_fraction": cfg["data"].get("val_fraction"),
                "batch_size": cfg["data"].get("batch_size"),
                "lr": cfg.get("optim", {}).get("optimizer", {}).get("lr"),
                "seed": cfg.get("seed"),
                "global_step": slim["global_step"],
                "epoch": slim["epoch"],
                "shape": shape,
            },
            "source": {"file": str(source), "sha256": source_sha, "bytes": source.stat().st_size},
            "shipped_by": {
                "command": ship_command,
                "commit": git_commit(REPO_ROOT),
                "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
                "torch": torch.__version__,
                "cpu": cpu_description(),
                "action_dim": keys.ACTION_DIM,
            },
        }
        notes = args.notes.read_text() if args.notes else ""
        atomic_write_text(staging / CARD_FILE, model_card(golden, notes))
        atomic_write_text(staging / GOLDEN_FILE, json.dumps(golden, indent=1) + "\n")
        target.mkdir(parents=True, exist_ok=True)
        for f in (CKPT_FILE, EXPORT_FILE, CARD_FILE, GOLDEN_FILE):  # the record last
            os.replace(staging / f, target / f)
        fsync_dir(target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    print(f"ship_policy: shipped {args.name} in {target}:")
    for f, info in golden["files"].items():
        print(f"  {f:<12} {info['bytes'] / 1e6:.2f} MB  sha256 {info['sha256']}")
    print("  episodes     " + ", ".join(f"{e['setting']}:{e['seed']}" for e in golden["episodes"]["records"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
