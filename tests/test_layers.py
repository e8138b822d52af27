"""The package's import directions: every module belongs to one layer and imports only the layers listed for it.

Read from the source with ``ast`` (every ``import`` and ``from ... import``, at module level or inside functions,
``TYPE_CHECKING`` blocks included), so a lazy import is held to the same rule. The layers and what each may import
are described in docs/architecture.md; change both together.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "detta_studio"

LAYERS: dict[str, set[str]] = {
    "core": {"__init__", "errors", "types", "geometry", "registry", "quiet"},
    "support": {"files", "paths", "progress", "metrics", "overlap", "config_cli", "datasets"},
    "algorithms": {"detect", "track", "analyze", "filters"},
    "recording": {"recording"},
    "synthetic": {"synthetic"},
    "pipeline": {"pipeline", "pipeline_options"},
    "training": {"training"},
    "runs": {"runs"},
    "evaluate": {"evaluate"},
    "report": {"report"},
    "viz": {"viz"},
    "live": {"live"},
    "studio": {"studio", "batch"},
    "bench": {"bench"},
    "commands": {"commands", "cli", "__main__"},
}
"""Layer → the top-level modules and subpackages of ``detta_studio`` in it."""

_BELOW_EVALUATE = {"core", "support", "algorithms", "recording", "synthetic", "pipeline", "training", "runs"}
MAY_IMPORT: dict[str, set[str]] = {
    "core": set(),
    "support": {"core"},
    "algorithms": {"core"},  # and each other's public names: see test_algorithms_use_each_others_public_names
    "recording": {"core", "support"},
    "synthetic": {"core", "support", "recording"},
    "pipeline": {"core", "support", "algorithms", "recording"},
    "training": {"core", "support", "algorithms", "recording", "synthetic"},
    "runs": {"core", "support", "algorithms", "recording", "pipeline"},
    "evaluate": _BELOW_EVALUATE,
    "report": _BELOW_EVALUATE | {"evaluate"},
    "viz": _BELOW_EVALUATE | {"evaluate", "report"},
    "live": _BELOW_EVALUATE | {"evaluate", "report", "viz"},
    "studio": _BELOW_EVALUATE | {"evaluate", "report", "viz", "live"},
    "bench": _BELOW_EVALUATE | {"evaluate", "report", "viz", "live", "studio"},
    "commands": set(LAYERS),
}
"""Layer → the other layers its modules may import (a layer may always import itself)."""

PRIVATE_IMPORTS_PENDING: set[tuple[str, str]] = set()
"""Imports of another module's private names still in the code, (importing module, name); each entry must still
occur, so the list only shrinks (empty: none is left)."""


def module_name(path: Path, package: Path = PACKAGE) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, package_root: Path = PACKAGE) -> list[tuple[int, str, list[str]]]:
    """(line, imported module, imported names) for every import of ``detta_studio`` in a file of the package at
    ``package_root``; relative imports resolved against the file's package."""
    module = module_name(path, package_root)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, []) for alias in node.names if alias.name.startswith("detta_studio")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "detta_studio" or target.startswith("detta_studio."):
                found.append((node.lineno, target, [alias.name for alias in node.names]))
    return found


def top_level(module: str) -> str:
    """``detta_studio.track.online`` → ``track``; ``detta_studio`` → ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


LAYER_OF = {name: layer for layer, names in LAYERS.items() for name in names}
SOURCES = sorted(PACKAGE.rglob("*.py"))


def imported_top_levels(target: str, names: list[str]) -> list[str]:
    """The top-level parts an import reaches: ``from detta_studio import synthetic`` reaches ``synthetic``."""
    if target == "detta_studio":
        return [name if name in LAYER_OF else "__init__" for name in names]
    return [top_level(target)]


def test_every_module_is_in_a_layer():
    missing = sorted({top_level(module_name(path)) for path in SOURCES} - set(LAYER_OF))
    assert not missing, f"detta_studio/{missing[0]} is in no layer: add it to LAYERS in tests/test_layers.py " \
                        "and to docs/architecture.md"


@pytest.mark.parametrize("path", SOURCES, ids=lambda path: str(path.relative_to(PACKAGE)))
def test_imports_point_down(path):
    module = module_name(path)
    layer = LAYER_OF.get(top_level(module))
    if layer is None:
        pytest.fail(f"{module} is in no layer (see test_every_module_is_in_a_layer)")
    allowed = MAY_IMPORT[layer] | {layer}
    for line, target, names in imports_of(path):
        for reached in imported_top_levels(target, names):
            target_layer = LAYER_OF.get(reached)
            assert target_layer in allowed, (
                f"{path.relative_to(PACKAGE.parent)}:{line}: {module} (layer {layer}) imports {target} "
                f"(layer {target_layer}); {layer} may import only {', '.join(sorted(allowed))}")


def test_algorithms_use_each_others_public_names():
    """An algorithm package imports another one only through its package (``from detta_studio.detect import X``),
    never a submodule or a private name."""
    algorithms = LAYERS["algorithms"]
    for path in SOURCES:
        module = module_name(path)
        if top_level(module) not in algorithms:
            continue
        for line, target, names in imports_of(path):
            reached = top_level(target)
            if reached in algorithms and reached != top_level(module):
                assert target == f"detta_studio.{reached}" and not any(private(n) for n in names), (
                    f"{path.relative_to(PACKAGE.parent)}:{line}: {module} imports {target} {names}: algorithm "
                    f"packages use each other's public names only (from detta_studio.{reached} import ...)")


def private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_imports() -> set[tuple[str, str]]:
    """(importing module, imported private name) for every import of another module's ``_name``."""
    found = set()
    for path in SOURCES:
        module = module_name(path)
        for _, target, names in imports_of(path):
            found |= {(module, f"{target}.{name}") for name in names if private(name) and target != module}
    return found


def test_no_module_imports_another_modules_private_names():
    found = private_imports()
    new = sorted(found - PRIVATE_IMPORTS_PENDING)
    assert not new, f"{new[0][0]} imports the private {new[0][1]}: make it public or move it"
    gone = sorted(PRIVATE_IMPORTS_PENDING - found)
    assert not gone, f"{gone[0]} no longer occurs: remove it from PRIVATE_IMPORTS_PENDING in tests/test_layers.py"


def test_the_checker_sees_a_wrong_way_import(tmp_path):
    """The reader of imports finds a relative, a lazy and a TYPE_CHECKING import (so none slips past)."""
    package = tmp_path / "detta_studio" / "detect"
    package.mkdir(parents=True)
    source = package / "example.py"
    source.write_text("from typing import TYPE_CHECKING\nfrom ..recording import reader\n"
                      "if TYPE_CHECKING:\n    from detta_studio.viz.options import RerunOutput\n"
                      "def f():\n    import detta_studio.bench.io\n")
    targets = [target for _, target, _ in imports_of(source, tmp_path / "detta_studio")]
    assert targets == ["detta_studio.recording", "detta_studio.viz.options", "detta_studio.bench.io"]
    assert [LAYER_OF[top_level(t)] for t in targets] == ["recording", "viz", "bench"]


def test_commands_share_flags_through_options_only():
    """A command module imports no other command module; what several share is in ``commands/_options.py``."""
    for path in sorted((PACKAGE / "commands").glob("*.py")):
        module = module_name(path)
        for line, target, names in imports_of(path):
            reached = [target] if target != "detta_studio.commands" else [f"{target}.{name}" for name in names]
            for other in reached:
                assert not other.startswith("detta_studio.commands.") or other in (module, "detta_studio.commands._options"), (
                    f"{path.relative_to(PACKAGE.parent)}:{line}: {module} imports {other}: move what commands share "
                    "into detta_studio/commands/_options.py")
