"""Imports flow one way: edge -> runtime -> sim/transport/relay -> wire/netem model -> core -> errors.

Checked statically over every module's import statements (including lazy imports inside
functions), so a reverse import fails here even when no test happens to execute it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[3] / "src" / "wavepeer"

# layer of each subpackage/module (higher may import lower, never the reverse)
LAYER = {
    "errors": 0, "logs": 0,
    "core": 1,
    "wire": 2, "netem.model": 2, "netem.spec": 2, "netem.units": 2, "security": 2,
    "transport": 3, "netem.relay": 3, "netem.timing": 3, "sim": 3,
    "runtime": 4, "config": 4,
    "experiments": 5, "plots": 5, "cli": 6, "__main__": 6, "__init__": 6,
}


def layer_of(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "wavepeer":
        return None
    rest = parts[1:]
    if not rest:
        return 0  # `from wavepeer import __version__`: the package root is lazy and light
    for n in (2, 1):
        key = ".".join(rest[:n])
        if key in LAYER:
            return LAYER[key]
    if rest[0] == "netem":  # netem/__init__: the pure part
        return 2
    return None


def modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC.parent).with_suffix("")
        name = ".".join(rel.parts)
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        out.append((name, path))
    return out


def imported(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text())
    found: set[str] = set()
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.add(name)
    return found


@pytest.mark.parametrize(("module", "path"), modules(), ids=[m for m, _ in modules()])
def test_imports_flow_one_way(module: str, path: Path) -> None:
    own = LAYER["__init__"] if module == "wavepeer" else layer_of(module)
    assert own is not None, f"{module} has no layer in the table: add it"
    for target in imported(path, module):
        other = layer_of(target)
        if other is None:
            continue
        assert other <= own, f"{module} (layer {own}) imports {target} (layer {other})"
