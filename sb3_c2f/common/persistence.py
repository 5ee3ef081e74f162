"""Saving and loading of the coarse-to-fine algorithms: atomic files, version and env stamps, clear refusals.

:class:`SafeSaving` sits between SB3's ``OffPolicyAlgorithm`` and the algorithms' base
(:class:`sb3_c2f.common.off_policy.C2FOffPolicyAlgorithm`): SB3's ``save``/``load`` and
``save_replay_buffer``/``load_replay_buffer`` with the same signatures, plus

- files written atomically (a temp file, then a rename: a crash mid-save leaves the previous file);
- models and buffers stamped with the package version and the env id, and a file of another version, or
  an env of another task, refused with the fix;
- a model's ``last_checkpoint`` (the file it was last saved to or loaded from), for error messages.
"""

from __future__ import annotations

import contextvars
import io
import json
import pathlib
import zipfile
from collections.abc import Iterable
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.save_util import load_from_pkl, open_path, save_to_pkl
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv

from sb3_c2f.common.buffers import DemoReplayBuffer
from sb3_c2f.common.utils import atomic_write, check_saved_version, package_version

SelfSaving = TypeVar("SelfSaving", bound="SafeSaving")

#: Set while :meth:`SafeSaving.load` rebuilds a model: its new (empty) buffer then only warns when it
#: would not fit in memory, so that a model loaded for inference, or before load_replay_buffer, still loads.
_LOADING: contextvars.ContextVar[bool] = contextvars.ContextVar("sb3_c2f_loading", default=False)


def is_loading() -> bool:
    """Whether :meth:`SafeSaving.load` is rebuilding a model in this context."""
    return _LOADING.get()


def env_id_of(env: Any) -> str | None:
    """The Gymnasium id of an env or of the envs of a VecEnv (None when unregistered or mixed)."""
    if env is None:
        return None
    try:
        specs = env.get_attr("spec") if isinstance(env, VecEnv) else [env.spec]
    except Exception:  # an env without a spec attribute
        return None
    ids = {getattr(spec, "id", None) for spec in specs}
    found = ids.pop() if len(ids) == 1 else None
    return found if isinstance(found, str) else None


def read_model_stamps(path: str | pathlib.Path | io.BufferedIOBase) -> dict[str, Any]:
    """The ``sb3_c2f_version`` and ``env_id`` a saved model holds (missing keys: not stamped).

    Only the archive's small ``data`` entry is read, not the parameters.

    :raises ValueError: when the file is not a complete model archive
    """
    if isinstance(path, io.BufferedIOBase):
        start = path.tell()
        try:
            data = _read_data_entry(path, "the model file object")
        finally:
            path.seek(start)
    else:
        file = open_path(path, "r", verbose=0, suffix="zip")
        try:
            data = _read_data_entry(file, str(path))
        finally:
            file.close()
    return {key: data.get(key) for key in ("sb3_c2f_version", "env_id") if key in data}


def _read_data_entry(file: Any, name: str) -> dict[str, Any]:
    try:
        with zipfile.ZipFile(file) as archive:
            if "data" not in archive.namelist():
                return {}
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, EOFError, json.JSONDecodeError) as exc:
        raise ValueError(
            f"{name} is not a complete model file ({type(exc).__name__}: {exc}); it may have been cut off while it "
            "was written. sb3-c2f writes models atomically, so the previous save of the same path is intact: load "
            "that one (or the last checkpoint)."
        ) from exc
    return data if isinstance(data, dict) else {}


class SafeSaving(OffPolicyAlgorithm):
    """SB3's persistence of an off-policy algorithm, made atomic and stamped (see the module docstring).

    Subclasses set :attr:`env_id` (``env_id_of(env)``) and :attr:`last_checkpoint` in their constructor.
    """

    #: The Gymnasium id of the task the model learns (stamped into saved files).
    env_id: str | None
    #: The file the model was last saved to or loaded from (``None``: neither).
    last_checkpoint: str | None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "last_checkpoint"]

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``; the model then belongs to the new env's task (stamped into later saves)."""
        super().set_env(env, force_reset)
        self.env_id = env_id_of(self.env) or getattr(self, "env_id", None)

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save``, written atomically when ``path`` is a file name, stamped with the package version
        and the env id (:meth:`load` checks both)."""
        self.sb3_c2f_version = package_version()
        if isinstance(path, io.BufferedIOBase):
            super().save(path, exclude, include)
        else:
            final = atomic_write(path, "zip", lambda f: OffPolicyAlgorithm.save(self, f, exclude, include))
            self.last_checkpoint = str(final)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfSaving],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfSaving:
        """SB3's ``load``, refusing with a clear error a file of another sb3-c2f version or an env of another task.

        To move a model to another task on purpose, load it without ``env`` and call ``set_env``.
        """
        stamps = read_model_stamps(path)
        name = "the model file object" if isinstance(path, io.BufferedIOBase) else f"The model file {path}"
        check_saved_version(stamps.get("sb3_c2f_version"), name)
        saved_env, given_env = stamps.get("env_id"), env_id_of(env)
        if env is not None and saved_env is not None and given_env is not None and saved_env != given_env:
            raise ValueError(
                f"{name} holds a model of {saved_env!r}, but the env given is {given_env!r}. Pass an env of the "
                f"task it was trained on; to move it to {given_env!r} on purpose, load it without env and call "
                "model.set_env(env)."
            )
        token = _LOADING.set(True)
        try:
            model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        except ValueError as exc:
            if "spaces do not match" not in str(exc):
                raise
            raise ValueError(
                f"{name} holds a model of {saved_env or 'another env'} whose spaces differ from the env given: {exc}. "
                "Pass the env (and wrappers, e.g. frame_stack) the model was trained with."
            ) from exc
        finally:
            _LOADING.reset(token)
        if not isinstance(path, io.BufferedIOBase):
            file = pathlib.Path(path)
            # SB3 reads "model" as "model.zip" when only the latter exists.
            model.last_checkpoint = str(file if file.exists() or file.suffix else file.with_suffix(".zip"))
        return model

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """Pickle the replay buffer (online and demo stores), atomically when ``path`` is a file name.

        A :class:`DemoReplayBuffer` is stamped with the package version and the env id
        (:meth:`load_replay_buffer` checks both).
        """
        if isinstance(self.replay_buffer, DemoReplayBuffer):
            self.replay_buffer.env_id = self.env_id
        if isinstance(path, io.BufferedIOBase):
            save_to_pkl(path, self.replay_buffer, self.verbose)
        else:
            atomic_write(path, "pkl", lambda f: save_to_pkl(f, self.replay_buffer, self.verbose))

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """SB3's ``load_replay_buffer``; a :class:`DemoReplayBuffer` of another version, env or spaces is refused.

        :raises ValueError: naming what differs
        """
        buffer = load_from_pkl(path, self.verbose)  # the buffer's __setstate__ checks the version
        if not isinstance(buffer, DemoReplayBuffer):
            super().load_replay_buffer(path, truncate_last_traj)
            return
        saved_env = getattr(buffer, "env_id", None)
        if saved_env is not None and self.env_id is not None and saved_env != self.env_id:
            raise ValueError(
                f"The replay buffer {path} holds transitions of {saved_env!r}, this model learns {self.env_id!r}: "
                "load the buffer saved with this model's task"
            )
        for name in ("observation_space", "action_space"):
            saved, own = getattr(buffer, name), getattr(self, name)
            if saved != own:
                raise ValueError(
                    f"The replay buffer {path} was built for the {name} {saved}, this model has {own}: load the buffer "
                    "saved with this model (same env, wrappers and frame_stack)"
                )
        self.replay_buffer = buffer
        buffer.device = self.device
