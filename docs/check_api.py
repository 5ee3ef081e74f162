"""Check that every public name of ``sb3_c2f``, ``sb3_c2f.baselines``, ``c2f_envs`` and ``c2f_episodes``
(their ``__all__``) has an entry in the built API reference (the site's ``objects.inv``).

A class or function counts under the module that defines it (``sb3_c2f.CQN`` is ``sb3_c2f.cqn.cqn.CQN``);
a constant under any module of its package. Usage: ``python docs/check_api.py [docs/_build/html]``.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

PACKAGES = ("sb3_c2f", "sb3_c2f.baselines", "c2f_envs", "c2f_episodes")


def inventory_names(site: Path) -> set[str]:
    """The Python object names a built site documents."""
    from sphinx.util.inventory import InventoryFile

    with open(site / "objects.inv", "rb") as f:
        inventory = InventoryFile.load(f, str(site), lambda base, uri: uri)
    data = getattr(inventory, "data", inventory)  # a dict before Sphinx 8.2, an _Inventory after
    return {name for kind, entries in data.items() if kind.startswith("py:") for name in entries}


def missing_entries(names: set[str]) -> list[str]:
    """Public names (``package.name``) without an entry in ``names``."""
    missing = []
    for package in PACKAGES:
        module = importlib.import_module(package)
        for public in module.__all__:
            obj = getattr(module, public)
            canonical = f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', '')}"
            if canonical in names or f"{package}.{public}" in names:
                continue
            top = package.split(".")[0]
            if not hasattr(obj, "__qualname__") and any(
                n.startswith(top + ".") and n.endswith("." + public) for n in names
            ):
                continue  # a constant, documented in the module that defines it
            missing.append(f"{package}.{public}")
    return missing


def main(argv: list[str]) -> int:
    site = Path(argv[0] if argv else Path(__file__).parent / "_build" / "html")
    missing = missing_entries(inventory_names(site))
    if missing:
        print(f"{len(missing)} public names have no API entry in {site}: {', '.join(missing)}", file=sys.stderr)
        return 1
    print(f"every public name of {', '.join(PACKAGES)} has an API entry in {site}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
