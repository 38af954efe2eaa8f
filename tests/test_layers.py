"""The package's layers: loading and running a policy needs neither the simulator nor gymnasium."""

from __future__ import annotations

import subprocess
import sys


def test_policy_export_models_and_runtime_import_without_mujoco_or_gymnasium():
    code = (
        "import sys\n"
        "import upp.policy, upp.export, upp.models, upp.camera, upp.runtime.loading, upp.runtime.controller\n"
        "import upp.models.object_encoder, upp.models.image_encoder, upp.checkpoint\n"
        "loaded = sorted(m for m in ('mujoco', 'gymnasium') if m in sys.modules)\n"
        "print(loaded)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]", f"imported the simulator stack: {res.stdout}"


# The layers, lowest first: a module may import its own group, any group of a lower layer, and
# within layer 2 the other layer-2 modules; never a group beside it in layer 1 or anything above.
LAYERS: list[dict[str, tuple[str, ...]]] = [
    {  # 0: core
        "core": (
            "upp",
            "upp.prompt",
            "upp.keys",
            "upp.camera",
            "upp.fileio",
            "upp.validate",
            "upp.normalize",
            "upp.progress",
            "upp.viz",
            "upp.procs",
            "upp.weights",
        ),
    },
    {  # 1: side by side, each on its own
        "sim": ("upp.sim",),
        "models": ("upp.models", "upp.objectives"),
        "data": ("upp.data",),
    },
    {
        "policy": (
            "upp.policy",
            "upp.lit",
            "upp.export",
            "upp.runtime",
            "upp.checkpoint",
            "upp.safe_instantiate",
        ),
        "arm": ("upp.arm",),
    },
    {
        "apps": (
            "upp.train",
            "upp.eval",
            "upp.collect",
            "upp.cli",
            "upp.data_cli",
            "upp.structured",
            "upp.conf",
            "upp.perception",
            "upp.gui",
            "upp.robot",
            "upp.clean",
        )
    },
]


def _group(module: str) -> tuple[int, str]:
    best: tuple[int, int, str] | None = None
    for level, groups in enumerate(LAYERS):
        for name, prefixes in groups.items():
            for p in prefixes:
                if (module == p or module.startswith(p + ".")) and (best is None or len(p) > best[0]):
                    best = (len(p), level, name)
    assert best is not None, f"{module} is in no layer: add it to tests/test_layers.py LAYERS"
    return best[1], best[2]


def _imports() -> dict[str, set[str]]:
    """Every module of upp -> the upp modules it imports (module level or inside functions)."""
    import ast

    from tests.conftest import REPO_ROOT

    edges: dict[str, set[str]] = {}
    for path in sorted((REPO_ROOT / "upp").rglob("*.py")):
        parts = path.relative_to(REPO_ROOT).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("upp"):
                targets.add(node.module)
            elif isinstance(node, ast.Import):
                targets |= {a.name for a in node.names if a.name.startswith("upp")}
        edges[module] = targets
    return edges


def test_no_module_imports_upwards_or_sideways():
    bad = []
    for module, targets in _imports().items():
        level, group = _group(module)
        for target in targets:
            t_level, t_group = _group(target)
            if t_level > level or (t_level == level == 1 and t_group != group):
                bad.append(f"{module} ({group}) -> {target} ({t_group})")
    assert not bad, "imports against the layers:\n" + "\n".join(sorted(bad))


def test_the_import_graph_has_no_cycle_between_groups():
    graph: dict[str, set[str]] = {}
    for module, targets in _imports().items():
        src = _group(module)[1]
        graph.setdefault(src, set()).update(_group(t)[1] for t in targets if _group(t)[1] != src)
    seen: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        if seen.get(node) == 1:
            raise AssertionError(f"cycle between groups: {' -> '.join([*path, node])}")
        if seen.get(node) == 2:
            return
        seen[node] = 1
        for nxt in graph.get(node, ()):
            visit(nxt, [*path, node])
        seen[node] = 2

    for node in graph:
        visit(node, [])
