"""Sphinx configuration of the sb3-c2f docs: ``make docs`` builds them into ``docs/_build/html``.

The pages are the markdown files of this folder (MyST), the notebooks with their stored outputs (myst-nb,
not executed at build time) and the API reference (autodoc over the reST docstrings). The build runs with
warnings as errors and nitpicky references. Links to other projects' docs go through intersphinx
inventories where this folder holds them (``_inventories/<project>.inv``); without one (CI has no internet)
references into that project are not checked.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path
from typing import Any

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

from sb3_c2f.version import __version__  # noqa: E402

project = "sb3-c2f"
author = "the sb3-c2f developers"
copyright = "2026, the sb3-c2f developers"
release = version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_nb",  # MyST markdown and notebooks
]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "_inventories", "Thumbs.db", ".DS_Store"]
html_theme = "furo"
html_title = f"sb3-c2f {release}"

# --- MyST and notebooks -----------------------------------------------------------------------------
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath", "colon_fence"]
nb_execution_mode = "off"  # the notebooks are shown with the outputs they were committed with
nb_merge_streams = True

# The notebooks live at the top level (notebooks/); Sphinx reads sources below this folder only.
_NOTEBOOKS = DOCS / "notebooks"
shutil.rmtree(_NOTEBOOKS, ignore_errors=True)
shutil.copytree(ROOT / "notebooks", _NOTEBOOKS, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))

# --- autodoc ----------------------------------------------------------------------------------------
autodoc_member_order = "bysource"
# Members by the module that defines them (a module's ``__all__`` may re-export other modules' names).
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_inherit_docstrings = False  # Gymnasium's and SB3's docstrings are theirs to document
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
autoclass_content = "class"

# --- references -------------------------------------------------------------------------------------
nitpicky = True
_INVENTORIES = {
    "python": "https://docs.python.org/3",
    "numpy": "https://numpy.org/doc/stable",
    "torch": "https://docs.pytorch.org/docs/stable",
    "stable_baselines3": "https://stable-baselines3.readthedocs.io/en/master",
    "gymnasium": "https://gymnasium.farama.org",
}
intersphinx_mapping = {
    name: (url, str(DOCS / "_inventories" / f"{name}.inv"))
    for name, url in _INVENTORIES.items()
    if (DOCS / "_inventories" / f"{name}.inv").exists()
}
# Names of other projects (and this code's import aliases of them, as they stand in the annotations): not
# checked where no inventory of theirs is shipped.
_EXTERNAL = {
    "python": r"(typing|collections|abc|pathlib|os|enum|dataclasses|argparse|contextlib|contextvars|weakref|"
    r"logging|io|types)\..*|Path|Any|Callable|Iterator|Iterable|Sequence|Mapping|TypeVar|Self|ClassVar|"
    r"Literal|NamedTuple|TypedDict|SupportsFloat|object|int|float|str|bool|bytes|dict|list|tuple|set|"
    r"frozenset|type|None|Ellipsis|NoneType|Exception|ValueError|TypeError|RuntimeError|KeyError|Warning|"
    r"UserWarning",
    "numpy": r"(np|numpy)\..*",
    "torch": r"(th|torch|nn|F)\..*",
    "stable_baselines3": r"(stable_baselines3|sb3_contrib)\..*|GymEnv|Schedule|PyTorchObs|MaybeCallback|"
    r"TrainFreq|RolloutReturn|ReplayBufferSamples|DictReplayBufferSamples|BaseCallback|BasePolicy|"
    r"OffPolicyAlgorithm|ReplayBuffer|DictReplayBuffer|BaseBuffer|VecEnv|VecNormalize|BaseFeaturesExtractor|"
    r"ActionNoise|Logger|TD3|SAC|TD3Policy|SACPolicy|GymObs|TensorDict",
    "gymnasium": r"(gymnasium|gym|spaces)\..*|Env|Wrapper|ObservationWrapper|ActionWrapper|Space|Box",
}
nitpick_ignore_regex = [
    (role, pattern) for name, pattern in _EXTERNAL.items() if name not in intersphinx_mapping for role in ("py:.*",)
]
nitpick_ignore_regex += [
    ("py:.*", r"(.*\.)?_\w+"),  # private helpers (the bases of some public classes)
    ("py:.*", r"(.*\.)?Self\w+"),  # the TypeVars of SB3's ``Self`` return types
    ("py:.*", r"(rich|inspect|importlib|ray|rliable|matplotlib|pandas|yaml|minari|metaworld|robosuite|mujoco)\..*"),
    ("py:.*", r"Module"),  # torch's nn.Module, as autodoc names the base of the networks
]


# --- public names -----------------------------------------------------------------------------------
def _resolve_public_name(app: Any, env: Any, node: Any, contnode: Any) -> Any:
    """Resolve a reference to a name as users import it (``sb3_c2f.CQN``, ``c2f_envs.generate_demos``, or a
    name a module imports, as its docstrings write it) to the entry of the module that defines it."""
    import importlib

    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"]
    candidates = [target]
    module_name = node.get("py:module")
    if module_name:
        candidates.append(f"{module_name}.{target}")
    for name in candidates:
        parts = name.split(".")
        obj = None
        for cut in range(len(parts) - 1, 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:cut]))
            except ImportError:
                continue
            try:
                for attr in parts[cut:]:
                    obj = getattr(obj, attr)
            except AttributeError:
                obj = None
            break
        canonical = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
        if obj is None or None in canonical or ".".join(canonical) == target:
            continue
        node["reftarget"] = ".".join(canonical)  # type: ignore[arg-type]
        domain = env.get_domain("py")
        return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], node["reftarget"], node, contnode)
    return None


def setup(app: Any) -> None:
    app.connect("missing-reference", _resolve_public_name)
