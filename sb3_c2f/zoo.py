"""rl-zoo3 integration: train and enjoy the coarse-to-fine algorithms with the zoo's CLI and log layout.

rl-zoo3 has no plug-in entry point for algorithms; its documented pattern is to add them to
the ``ALGOS`` dict before calling its ``train()``. This module does that, points the zoo at
``zoo_configs/<algo>.yml`` unless ``--conf-file`` is given, imports ``c2f_envs`` so its tasks
are registered, and can generate scripted demonstrations for the run::

    python -m sb3_c2f.zoo train --algo cqn --env C2F/FineReach-v0 --demos 20 -n 4000
    python -m sb3_c2f.zoo enjoy --algo cqn --env C2F/FineReach-v0 -f logs/ --no-render

Logs go to ``logs/{algo}/{env}_{N}/`` as with any zoo run (``rl_zoo3 plot_train`` reads them).
Needs the ``zoo`` extra: ``pip install 'sb3-c2f[zoo]'``.
"""

from __future__ import annotations

import sys
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent.parent / "zoo_configs"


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
    import c2f_envs  # noqa: F401  (task registration)
    import c2f_envs.toy  # noqa: F401

    algo = _option(rest, "--algo") or "cqn"
    env_id = _option(rest, "--env")
    n_demos = _pop_option(rest, "--demos")
    if command == "train":
        if "--conf-file" not in rest and "-conf" not in rest:
            rest += ["--conf-file", str(CONFIG_DIR / f"{algo}.yml")]
        if n_demos is not None:
            if env_id is None:
                raise SystemExit("--demos needs --env")
            from sb3_c2f.common.demos import save_episodes
            from sb3_c2f.run import make_demos

            path = save_episodes(
                Path("logs") / "demos" / f"{env_id.replace('/', '_')}_{n_demos}.npz",
                make_demos(env_id, int(n_demos), seed=0),
            )
            rest += ["-params", f"demonstrations:{str(path)!r}"]
        from rl_zoo3.train import train as zoo_main
    else:
        from rl_zoo3.enjoy import enjoy as zoo_main
    sys.argv = [f"rl_zoo3 {command}", *rest]
    zoo_main()


if __name__ == "__main__":
    main()
