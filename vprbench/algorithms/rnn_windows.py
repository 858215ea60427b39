"""A vanilla tanh RNN over the causal windows of one sequence, with its backward written out.

FlyNet+RNN trains on every window of ``window`` consecutive frames ending at frame t (the first
frames padded by repeating frame 0). Step k of every window reads frame t - window + 1 + k, so the
pre-activations of the N windows at step k are the rows k .. k + N - 1 of one ``(N + window - 1, H)``
matrix ``p`` (one row per padded frame): the input projection is taken once per frame, not once per
window slot. :func:`window_rnn` runs the recurrence ``h_0 = tanh(p_0)``, ``h_k = tanh(p_k + h_{k-1}
W^T)`` and returns the last hidden state; its backward does the ``window - 1`` sequential ``dh`` GEMMs,
then ``dW`` as one GEMM over all steps, with tanh's derivative in place and no per-step allocation.

:func:`reference_training` is the network's training by autograd (as first written: sliced steps and
Adam's per-tensor loop; or through the network's own forward), kept as the reference the written-out
path is tested and measured against. This module imports torch: import it only where a network is trained.
"""

from __future__ import annotations

from typing import Any

import torch


def _mm_dtype() -> torch.dtype | None:
    """The dtype of the matrix products: torch.autocast's CPU dtype where it is on, else None (as given)."""
    return torch.get_autocast_dtype("cpu") if torch.is_autocast_enabled("cpu") else None


def _narrow(t: torch.Tensor, dtype: torch.dtype | None) -> torch.Tensor:
    return t if dtype is None else t.to(dtype)


class _WindowRNN(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, p: torch.Tensor, w_hh: torch.Tensor, window: int) -> torch.Tensor:
        n = p.shape[0] - window + 1
        dtype = _mm_dtype()
        with torch.autocast("cpu", enabled=False):
            p = p.to(w_hh.dtype)
            w_t = _narrow(w_hh.detach().t(), dtype)
            hs = p.new_empty(window, n, p.shape[1])  # h_0 .. h_{window-1}, kept for the backward
            torch.tanh(p[:n], out=hs[0])
            for k in range(1, window):
                if dtype is None:
                    torch.mm(hs[k - 1], w_t, out=hs[k]).add_(p[k : k + n])
                else:  # the product in autocast's dtype, the sum and the state in w_hh's
                    torch.add(p[k : k + n], torch.mm(hs[k - 1].to(dtype), w_t), out=hs[k])
                hs[k].tanh_()
        ctx.save_for_backward(hs, w_hh)
        ctx.mm_dtype = dtype
        return hs[-1].clone()

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor):
        hs, w_hh = ctx.saved_tensors
        dtype = ctx.mm_dtype
        window, n, units = hs.shape
        tanh_backward = torch.ops.aten.tanh_backward.grad_input
        with torch.autocast("cpu", enabled=False):
            w = _narrow(w_hh.detach(), dtype)
            deltas = torch.empty_like(hs)  # dL/d(pre-activation) of every step
            tanh_backward(grad.to(hs.dtype), hs[-1], grad_input=deltas[-1])
            for k in range(window - 1, 0, -1):
                if dtype is None:
                    dh = torch.mm(deltas[k], w, out=deltas[k - 1])
                else:  # the product in autocast's dtype, widened by tanh's derivative
                    dh = torch.mm(deltas[k].to(dtype), w)
                tanh_backward(dh, hs[k - 1], grad_input=deltas[k - 1])
            grad_w = None
            if ctx.needs_input_grad[1]:  # one product over all steps: sum_k delta_k^T h_{k-1}
                steps, prev = deltas[1:].reshape(-1, units), hs[:-1].reshape(-1, units)
                grad_w = torch.mm(_narrow(steps.t(), dtype), _narrow(prev, dtype)).to(w_hh.dtype)
            grad_p = hs.new_zeros(n + window - 1, units)
            for k in range(window):
                grad_p[k : k + n] += deltas[k]
        return grad_p, grad_w, None


def window_rnn(p: torch.Tensor, w_hh: torch.Tensor, window: int) -> torch.Tensor:
    """The last hidden state ``(N, H)`` of a tanh RNN over the N causal windows of a sequence.

    ``p``: ``(N + window - 1, H)`` pre-activations (input projection plus both biases) of the padded
    frames, row j being frame j - window + 1 (frame 0 for the first ``window - 1`` rows); ``w_hh``:
    the ``(H, H)`` recurrent weights. Differentiable in both. Under ``torch.autocast("cpu")`` the
    matrix products run in autocast's dtype and the state stays fp32.
    """
    if p.ndim != 2 or p.shape[0] < window or window < 1:
        raise ValueError(f"window_rnn: p must be (N + window - 1, H) with N >= 1, got {tuple(p.shape)}")
    return _WindowRNN.apply(p, w_hh, window)


def first_path_forward(net: Any, x: torch.Tensor) -> torch.Tensor:
    """FlyNet+RNN's forward as first written: the input projection sliced per step (the reference)."""
    r = net.rnn
    u = net.project(x)
    h = torch.tanh(u[:, 0])
    for t in range(1, u.shape[1]):
        h = torch.tanh(u[:, t] + h @ r.weight_hh_l0.T)
    return net.out(h)


def reference_training(net: Any, x: torch.Tensor, epochs: int, lr: float, first: bool = False) -> None:
    """Train ``net`` by autograd on the windows ``x`` (N, window, n), window t being class t: the
    reference of :func:`window_rnn`'s training. ``first=False``: through ``net(x)`` with multi-tensor
    Adam (flynet+rnn's training before the written-out backward); ``first=True``: through
    :func:`first_path_forward` with Adam's per-tensor loop (as first written)."""
    labels, loss = torch.arange(len(x), device=x.device), torch.nn.CrossEntropyLoss()
    opt = torch.optim.Adam(net.parameters(), lr=lr, foreach=not first)
    net.train()
    for _ in range(epochs):
        opt.zero_grad(set_to_none=True)
        loss(first_path_forward(net, x) if first else net(x), labels).backward()
        opt.step()
