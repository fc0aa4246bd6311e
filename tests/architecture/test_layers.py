"""The layers are true by construction (issue 27 item 4): every import in psychoclick/ and
analysis/, at module level or inside a function, goes down the layers or stays in its own
package, and no two packages import each other. The one exception is the package's face,
psychoclick/__init__.py, whose lazy ``__getattr__`` hands on psychoclick.api."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: bottom to top; a module may import its own package and any package of a lower layer
LAYERS: tuple[tuple[str, ...], ...] = (
    ("psychoclick.errors", "psychoclick.names", "psychoclick.seeds", "psychoclick.components",
     "psychoclick.progress", "psychoclick.outputs", "psychoclick.yaml_lines",
     "psychoclick.adaptive", "psychoclick.record"),
    ("psychoclick.seedtree", "analysis"),
    ("psychoclick.physics",),
    ("psychoclick.device",),
    ("psychoclick.participant",),
    ("psychoclick.experiment",),
    ("psychoclick.session",),
    ("psychoclick.simulate", "psychoclick.export", "psychoclick.viewer"),
    ("psychoclick.api",),
    ("psychoclick.cli", "psychoclick.__main__"),
)
FACE = "psychoclick"  # psychoclick/__init__.py


def _package(module: str) -> str:
    """The layer unit a module belongs to (the longest prefix in LAYERS)."""
    best = ""
    for layer in LAYERS:
        for unit in layer:
            if (module == unit or module.startswith(unit + ".")) and len(unit) > len(best):
                best = unit
    return best or module


def _layer(unit: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if unit in layer)


def _modules() -> dict[str, Path]:
    out = {}
    for top in ("psychoclick", "analysis"):
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def _imports(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = module.split(".")[:-node.level] if not path.name == "__init__.py" \
                    else module.split(".")[:len(module.split(".")) - node.level + 1]
                found.add(".".join([*base, *(node.module.split(".") if node.module else [])]))
            else:
                found.add(node.module or "")
                found |= {f"{node.module}.{a.name}" for a in node.names}
    return {m for m in found if m.split(".")[0] in ("psychoclick", "analysis")}


def _edges() -> dict[tuple[str, str], list[str]]:
    modules = _modules()
    edges: dict[tuple[str, str], list[str]] = {}
    for name, path in modules.items():
        if name == FACE:
            continue
        src = _package(name)
        for target in _imports(path, name):
            if target not in modules and target.rsplit(".", 1)[0] in modules:
                target = target.rsplit(".", 1)[0]  # "from pkg import name": the module pkg
            if target not in modules or target == FACE:
                continue
            dst = _package(target)
            if dst != src:
                edges.setdefault((src, dst), []).append(f"{name} -> {target}")
    return edges


def test_every_module_has_a_layer():
    units = {_package(m) for m in _modules()} - {FACE}
    known = {u for layer in LAYERS for u in layer}
    assert units <= known, sorted(units - known)


def test_no_import_runs_up_the_layers():
    upward = [where for (src, dst), where in _edges().items() if _layer(dst) > _layer(src)]
    assert not upward, upward


def test_no_two_packages_import_each_other():
    edges = _edges()
    both = sorted({tuple(sorted(pair)) for pair in edges if pair[::-1] in edges})
    assert not both, [(p, edges[p][:2], edges[p[::-1]][:2]) for p in both]
