"""The non-finite loss check of the coarse-to-fine updates: a NaN or inf loss never reaches the networks.

Used by :meth:`sb3_c2f.common.off_policy.C2FOffPolicyAlgorithm._optimize` (each update) and ``train()``
(each call). The loss is a weighted sum of its terms, so it is non-finite whenever one of them is: one
``isfinite`` on the detached loss is the whole check.
"""

from __future__ import annotations

import math

import torch as th


class NonFiniteLossError(FloatingPointError):
    """A loss of an update was NaN or inf; training stopped before the optimizer step wrote it into the networks.

    :param update: the number of the update (``_n_updates`` counting it)
    :param terms: the loss and its terms at that update
    :param last_checkpoint: the file the model was last saved to or loaded from (None: neither)
    :param message: the error message
    """

    def __init__(self, update: int, terms: dict[str, float], last_checkpoint: str | None, message: str) -> None:
        super().__init__(message)
        self.update = update
        self.terms = terms
        self.last_checkpoint = last_checkpoint


class LossGuard:
    """Checks the loss of every update, at once on a CPU, once per ``train()`` call on an accelerator.

    On a CPU the check reads the loss at once (there is no device to wait for; a few microseconds) and a
    non-finite loss raises :class:`NonFiniteLossError` before ``backward``, so the networks and the
    optimizer keep the state of the previous update. On an accelerator reading it would stall the device
    at every update: the flag stays on the device, a non-finite update's gradients are zeroed there (the
    weights stay finite; the optimizer's momentum still moves them), and :meth:`end_call` reads all flags
    of the call at once and raises.

    :param deferred: check on the device, once per call (accelerators)
    """

    def __init__(self, deferred: bool) -> None:
        self.deferred = deferred
        self.flags: list[th.Tensor] = []
        #: The number of the update being made inside a ``train()`` call (None outside one).
        self.update: int | None = None

    def before_backward(
        self, loss: th.Tensor, terms: dict[str, th.Tensor], n_updates: int, last_checkpoint: str | None
    ) -> None:
        """Raise when the loss is not finite (immediate mode), before anything is written."""
        if not self.deferred and not math.isfinite(loss.detach().item()):
            update = n_updates + 1 if self.update is None else self.update
            raise non_finite_error(update, {"loss": loss, **terms}, last_checkpoint)

    def after_backward(self, loss: th.Tensor, optimizer: th.optim.Optimizer) -> None:
        """Deferred mode: zero the gradients of a non-finite update on the device and keep its flag."""
        if not self.deferred:
            return
        finite = th.isfinite(loss.detach())
        for group in optimizer.param_groups:
            for param in group["params"]:
                if param.grad is not None:
                    param.grad.masked_fill_(~finite, 0.0)
        self.flags.append(finite)

    def end_call(self, stats: dict[str, list[th.Tensor]], n_updates: int, last_checkpoint: str | None) -> None:
        """Raise for the first non-finite update of the ``train()`` call that made ``n_updates`` (one sync)."""
        if not self.flags:
            return
        flags = th.stack(self.flags)
        self.flags = []
        if bool(flags.all()):
            return
        first = int((~flags).nonzero()[0, 0])
        terms = {key: values[first] for key, values in stats.items() if key.endswith("loss")}
        raise non_finite_error(n_updates - len(flags) + first + 1, terms, last_checkpoint, deferred=True)


def non_finite_error(
    update: int, terms: dict[str, th.Tensor], last_checkpoint: str | None, deferred: bool = False
) -> NonFiniteLossError:
    """The error for a non-finite loss at ``update``, naming its terms, the state of the networks and the way back."""
    values = {key: float(value.detach().float().reshape(-1)[0]) for key, value in terms.items()}
    listed = ", ".join(f"{key}={value:.6g}" for key, value in values.items())
    if deferred:
        state = (
            "its gradients were zeroed on the device, so the weights are finite but moved on with the "
            "optimizer's momentum until the end of that train() call"
        )
    else:
        state = f"nothing was written into the networks: they hold the weights after update {update - 1}"
    checkpoint = last_checkpoint or "none (this model was neither saved nor loaded in this process)"
    message = (
        f"Non-finite loss at update {update} ({listed}); training stopped: {state}. Last checkpoint: "
        f"{checkpoint}. Likely causes: non-finite rewards or observations (check_finite='warn' lets them into the "
        "buffer), or a step size too large for the data (lower learning_rate, set max_grad_norm). Fix the cause, "
        "then resume from the checkpoint (model = CQN.load(path, env); model.load_replay_buffer(...))."
    )
    return NonFiniteLossError(update, values, last_checkpoint, message)
