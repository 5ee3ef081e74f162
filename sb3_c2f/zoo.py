"""rl-zoo3 integration: train and enjoy the coarse-to-fine algorithms with the zoo's CLI and log layout.

rl-zoo3 has no plug-in entry point for algorithms; its documented pattern is to add them to
the ``ALGOS`` dict before calling its ``train()``. This module does that, points the zoo at
``zoo_configs/<algo>.yml`` unless ``--conf-file`` is given, imports ``c2f_envs`` so its tasks
are registered, and can generate scripted demonstrations for the run::

    python -m sb3_c2f.zoo train --algo cqn --env C2F/FineReach-v0 --demos 20 -n 4000
    python -m sb3_c2f.zoo enjoy --algo cqn --env C2F/FineReach-v0 -f logs/ --no-render

Logs go to ``logs/{algo}/{env}_{N}/`` as with any zoo run (``rl_zoo3 plot_train`` reads them).
Needs the ``zoo`` extra: ``pip install 'sb3-c2f[zoo]'``.

A config entry with ``demo_action_scaling: true`` (CQN paper, appendix B) needs ``--demos``: the
wrapper computes :class:`~sb3_c2f.common.wrappers.DemoActionScaling` bounds from the demos, writes
a copy of the entry with the wrapper as ``env_wrapper`` (so ``enjoy`` rebuilds it from the run's
``config.yml``) and passes the demos in the wrapper's action units.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sb3_c2f.common.demos import Episode

#: The configs in a source checkout (``zoo_configs/`` at the top of the repository).
CONFIG_DIR = Path(__file__).resolve().parent.parent / "zoo_configs"
#: Key of a config entry that turns on data-driven action scaling (not an algorithm argument).
DEMO_ACTION_SCALING = "demo_action_scaling"


def config_dir() -> Path:
    """Folder of the ``<algo>.yml`` files: the installed package data, else the source checkout's."""
    from importlib import resources

    try:
        path = Path(str(resources.files("sb3_c2f.zoo_configs")))
    except ModuleNotFoundError:
        # An editable install made before zoo_configs became package data.
        return CONFIG_DIR
    return path if path.is_dir() else CONFIG_DIR


def read_entry(conf_file: Path, env_id: str) -> tuple[dict[str, Any], bool] | None:
    """The hyperparameters of ``env_id`` in an rl-zoo3 config file, or its ``default`` entry when it has none.

    The one reader of ``zoo_configs/`` files (the zoo CLI here, the benchmark's ``algos.load_hyperparams``).

    :return: ``(entry, from_default)``, or ``None`` when the file has neither entry
    """
    import yaml

    table = yaml.safe_load(Path(conf_file).read_text()) or {}
    for key, from_default in ((env_id, False), ("default", True)):
        if isinstance(table.get(key), dict):
            return dict(table[key]), from_default
    return None


def scaled_config(conf_file: Path, env_id: str, demos: list[Episode], out: Path) -> tuple[Path, list[Episode]] | None:
    """Honour ``demo_action_scaling`` of ``env_id``'s entry (or ``default``) in ``conf_file``.

    :return: ``None`` when the entry does not have the key; otherwise the path of a config with the key
        replaced by the equivalent ``env_wrapper`` and the demos in the wrapper's units
    """
    import gymnasium as gym
    import yaml

    from sb3_c2f.common.wrappers import DemoActionScaling

    found = read_entry(conf_file, env_id)
    if found is None or DEMO_ACTION_SCALING not in found[0]:
        return None
    entry = found[0]
    if entry.pop(DEMO_ACTION_SCALING):
        if not demos:
            raise SystemExit(
                f"{conf_file} sets {DEMO_ACTION_SCALING}: true for {env_id}, which needs demonstrations: add --demos N"
            )
        env = DemoActionScaling.from_demos(gym.make(env_id, **(entry.get("env_kwargs") or {})), demos, keep_dims=(-1,))
        wrappers = entry.get("env_wrapper") or []
        wrappers = [wrappers] if isinstance(wrappers, str | dict) else list(wrappers)
        # Innermost wrapper: the zoo applies the list in order on the env it made.
        entry["env_wrapper"] = [
            {"sb3_c2f.common.wrappers.DemoActionScaling": {"low": env.low.tolist(), "high": env.high.tolist()}},
            *wrappers,
        ]
        demos = env.scale_episodes(demos)
        env.close()
    path = out / f"{conf_file.stem}_{env_id.replace('/', '_')}.yml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({env_id: entry}, sort_keys=False))
    return path, demos


def register_zoo_algos() -> None:
    """Add ``cqn`` (and ``arsq`` when available) to rl-zoo3's algorithm table."""
    try:
        from rl_zoo3.utils import ALGOS
    except ImportError as exc:
        raise ImportError("The zoo integration needs rl-zoo3: pip install 'sb3-c2f[zoo]'") from exc
    import sb3_c2f

    ALGOS["cqn"] = sb3_c2f.CQN
    if hasattr(sb3_c2f, "ARSQ"):
        ALGOS["arsq"] = sb3_c2f.ARSQ


def _pop_option(argv: list[str], name: str) -> str | None:
    if name not in argv:
        return None
    i = argv.index(name)
    value = argv[i + 1]
    del argv[i : i + 2]
    return value


def _option(argv: list[str], *names: str) -> str | None:
    for name in names:
        if name in argv:
            return argv[argv.index(name) + 1]
    return None


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("train", "enjoy"):
        raise SystemExit("usage: python -m sb3_c2f.zoo {train,enjoy} --algo cqn --env ENV_ID [zoo options]")
    command, rest = argv[0], argv[1:]
    register_zoo_algos()
    import c2f_envs  # noqa: F401  (task registration, the toy tasks included)

    algo = _option(rest, "--algo") or "cqn"
    env_id = _option(rest, "--env")
    n_demos = _pop_option(rest, "--demos")
    if command == "train":
        conf_file = Path(_pop_option(rest, "--conf-file") or _pop_option(rest, "-conf") or config_dir() / f"{algo}.yml")
        if n_demos is not None and algo not in ("cqn", "arsq"):
            raise SystemExit(
                f"--demos feeds cqn/arsq only; to train {algo} with the same demos in a demo replay buffer, "
                "use python -m sb3_c2f.benchmark"
            )
        demos: list[Episode] | None = None
        if n_demos is not None:
            if env_id is None:
                raise SystemExit("--demos needs --env")
            from sb3_c2f.run import make_demos

            demos = make_demos(env_id, int(n_demos), seed=0)
        if env_id is not None and conf_file.exists():
            scaled = scaled_config(conf_file, env_id, demos or [], Path("logs") / "demos")
            if scaled is not None:
                conf_file = scaled[0]
                demos = scaled[1] if demos is not None else None
        rest += ["--conf-file", str(conf_file)]
        if demos is not None:
            from sb3_c2f.common.demos import save_episodes

            assert env_id is not None
            path = save_episodes(Path("logs") / "demos" / f"{env_id.replace('/', '_')}_{n_demos}.npz", demos)
            item = f"demonstrations:{str(path)!r}"
            # One -params list: argparse keeps only the last occurrence of the option.
            if "-params" in rest:
                rest.insert(rest.index("-params") + 1, item)
            else:
                rest += ["-params", item]
        from rl_zoo3.train import train as zoo_main
    else:
        from rl_zoo3.enjoy import enjoy as zoo_main
    sys.argv = [f"rl_zoo3 {command}", *rest]
    zoo_main()


if __name__ == "__main__":
    main()
