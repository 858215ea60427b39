"""Torch plumbing of the FlyNet family: the base class of its methods, full-batch Adam, FlyNet's FC softmax.

:class:`TorchMethod` is not a method itself: it brings the FNA front end (``FNA_OPTIONS``), the
training options (``TRAIN_OPTIONS``: epochs, lr, device, model files) and the model files (one
``.npz`` holding the FNA matrix, the trained weights and the config). :class:`FlyNetSoftmax` adds
FlyNet's classifier (FNA codes -> ``Linear(n, N)`` -> softmax over places), which ``flynet``,
``flynet+seqslam`` and ``flynet+cann`` share. Torch is imported inside functions only.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from vprbench.algorithms.fna import FNA_KEYS, FNA_OPTIONS, fna_connections, fna_encode, fna_matrix
from vprbench.algorithms.resize import Preprocess
from vprbench.api.method import MatchResult, Method
from vprbench.core.errors import UserError
from vprbench.core.options import Option

#: training and model-file options of every torch method of the family
TRAIN_OPTIONS: dict[str, Option] = {
    "epochs": Option(200, "full-batch Adam steps", low=0, high=1_000_000),
    "lr": Option(0.001, "Adam learning rate", low=1e-12, high=100.0),
    "device": Option("cpu", "torch device: cpu, cuda or cuda:N"),
    "save_model": Option("", "write the trained model (.npz) to this path"),
    "load_model": Option("", "read a model (.npz) from this path instead of training"),
}


def check_device(owner: str, device: str) -> None:
    """A :class:`UserError` unless ``device`` is ``cpu`` or ``cuda[:N]`` with a GPU torch can see."""
    if not (device == "cpu" or device.startswith("cuda")):
        raise UserError(f"{owner}: device must be 'cpu' or 'cuda[:N]', got {device!r}")
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise UserError(f"{owner}: device {device!r} asked for, but torch sees no GPU; use --device cpu")


def adam_full_batch(params: Iterable[Any], loss_fn: Callable[[], Any], epochs: int, lr: float) -> None:
    """``epochs`` Adam steps on the whole batch: ``loss_fn()`` gives the loss of the current parameters.

    ``foreach=True``: one multi-tensor update per step (bit-identical to the per-tensor loop on CPU).
    """
    import torch

    opt = torch.optim.Adam(params, lr=lr, foreach=True)
    for _ in range(epochs):
        opt.zero_grad(set_to_none=True)
        loss = loss_fn()
        loss.backward()
        opt.step()


def train_fc(codes: np.ndarray, seed: int, epochs: int, lr: float, device: Any) -> np.ndarray:
    """Train ``Linear(n, N, bias=False)`` on one code per class; returns the (N, n) weights.

    Initialised uniform(+-1/sqrt(n)) from a torch Generator seeded by ``seed``; Adam, cross-entropy.
    """
    import torch

    gen = torch.Generator().manual_seed(int(seed))
    n_ref, n = codes.shape
    bound = 1.0 / np.sqrt(n)
    weight = torch.empty(n_ref, n).uniform_(-bound, bound, generator=gen).to(device).requires_grad_()
    x = torch.from_numpy(codes.astype(np.float32)).to(device)
    labels = torch.arange(n_ref, device=device)
    loss = torch.nn.CrossEntropyLoss()
    adam_full_batch([weight], lambda: loss(x @ weight.T, labels), epochs, lr)
    return weight.detach().cpu().numpy()


def fc_softmax(codes: np.ndarray, fc: np.ndarray, device: Any) -> np.ndarray:
    """Softmax over places of ``codes @ fc.T``, (n_query, n_ref) float32."""
    import torch

    with torch.no_grad():
        q = torch.from_numpy(codes.astype(np.float32)).to(device)
        w = torch.from_numpy(fc).to(device)
        return torch.softmax(q @ w.T, dim=1).cpu().numpy()


def rnn_classifier(n_in: int, fc_units: int, rnn_units: int, n_out: int, seed: int, device: Any):
    """FlyNet+RNN's network: ``Linear(n_in, fc_units)`` (no bias, no activation) -> ``RNN(rnn_units, tanh)``
    -> ``Linear(rnn_units, n_out)`` on the last hidden state; input (batch, window, n_in).

    Weights: torch's defaults under ``torch.manual_seed(seed)`` inside ``torch.random.fork_rng``
    (the global RNG is left as it was).
    """
    import torch
    from torch import nn

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.fc = nn.Linear(n_in, fc_units, bias=False)
            self.rnn = nn.RNN(fc_units, rnn_units, nonlinearity="tanh", batch_first=True)
            self.out = nn.Linear(rnn_units, n_out)

        def forward(self, x):
            # FC has no activation or bias, so rnn(fc(x)) = tanh(x (W_ih W_fc)^T + ...): the same
            # function and gradients, with the 1000-wide product taken once per step, not per frame
            # unbind, not u[:, t]: one backward node stacks the step gradients, where slicing made
            # a zero-filled gradient of all of u per step (the same values, most of the time)
            u = self.project(x).unbind(1)
            w_hh = self.rnn.weight_hh_l0.T
            h = torch.tanh(u[0])
            for u_t in u[1:]:
                h = torch.tanh(u_t + h @ w_hh)
            return self.out(h)

        def project(self, x):
            """The input projection of every frame: ``x (W_ih W_fc)^T`` plus both RNN biases."""
            r = self.rnn
            return x @ (r.weight_ih_l0 @ self.fc.weight).T + (r.bias_ih_l0 + r.bias_hh_l0)

        def forward_windows(self, codes, window: int):
            """Logits of the N causal windows of one sequence ``codes`` (N, n_in), as ``forward`` on
            ``causal_windows(codes, window)``: the input projection once per frame, the recurrence
            through :func:`vprbench.algorithms.rnn_windows.window_rnn` (its backward written out)."""
            from vprbench.algorithms.rnn_windows import window_rnn

            padded = codes[torch.arange(1 - window, len(codes), device=codes.device).clamp_(min=0)]
            return self.out(window_rnn(self.project(padded), self.rnn.weight_hh_l0, window))

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = Net()
    return net.to(device)


#: matrix-product precisions of flynet+rnn's training
PRECISIONS = ("fp32", "bf16")


def native_bf16() -> bool:
    """Whether this CPU multiplies bf16 natively (AMX or AVX512_BF16), as torch's CPU probe says."""
    import torch

    probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(getattr(torch.cpu, name, lambda: False)() for name in probes)


def check_precision(owner: str, precision: str, device: str) -> None:
    """A :class:`UserError` for ``bf16`` where the matrix products cannot run in native bf16 here."""
    if precision != "bf16":
        return
    if device != "cpu":
        raise UserError(f"{owner}: precision 'bf16' is for --device cpu (got {device!r}); use precision=fp32")
    if not native_bf16():
        raise UserError(
            f"{owner}: precision 'bf16' needs a CPU with native bf16 (AMX or AVX512_BF16), "
            "and this one has neither; use precision=fp32"
        )


def train_rnn(net: Any, codes: np.ndarray, window: int, epochs: int, lr: float, precision: str = "fp32"):
    """Train :func:`rnn_classifier`'s network: place t is class t, its input the window ending at t.

    All N windows are one full batch (:meth:`forward_windows`: the projection once per frame, the
    recurrence's backward written out), cross-entropy, ``epochs`` Adam steps at ``lr``. ``precision``
    ``bf16``: the matrix products under ``torch.autocast("cpu", bfloat16)``; weights, the RNN's state
    and the loss stay fp32.
    """
    import torch

    device = next(net.parameters()).device
    x = torch.from_numpy(np.ascontiguousarray(codes, dtype=np.float32)).to(device)
    labels = torch.arange(len(x), device=device)
    loss = torch.nn.CrossEntropyLoss()
    bf16 = precision == "bf16"

    def loss_fn():
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            logits = net.forward_windows(x, window)
        return loss(logits.float(), labels)

    net.train()
    adam_full_batch(net.parameters(), loss_fn, epochs, lr)


def causal_windows(codes: np.ndarray, length: int, device: Any):
    """(N, length, n) float tensor: row t holds frames t-length+1 .. t, edge-padded at the start."""
    import torch

    idx = np.maximum(np.arange(len(codes))[:, None] - np.arange(length - 1, -1, -1)[None, :], 0)
    return torch.from_numpy(codes[idx].astype(np.float32)).to(device)


class TorchMethod(Method):
    """Shared by the torch methods of the family: the FNA front end, ``device`` and the model files.

    Subclasses set ``model_kind`` (which model files fit), ``output_weight_key`` (the weight whose
    rows are the places) and implement :meth:`weights`.
    """

    options = {**FNA_OPTIONS, **TRAIN_OPTIONS}
    output_weight_key = "fc"
    #: which model files fit: flynet, flynet+seqslam and flynet+cann share FlyNet's
    model_kind = "flynet"

    def check_config(self) -> None:
        o = self.opts
        check_device(self.name, o.device)
        fna_connections(o.width * o.height, o.fna_fraction)

    def setup(self) -> None:
        self.fna_index  # noqa: B018 (draw the FNA matrix, or read the model file, before any frame)

    @property
    def device(self):
        import torch

        return torch.device(self.opts.device)

    def preprocess(self) -> Preprocess:
        o = self.opts
        return Preprocess(width=o.width, height=o.height, grey=True, interpolation=o.interpolation)

    # the FNA matrix: drawn from the seed, or read from ``load_model`` before the first frame
    @property
    def fna_index(self) -> np.ndarray:
        if getattr(self, "_fna_index", None) is None:
            o = self.opts
            if o.load_model:
                self._load_file(o.load_model)
            else:
                self._fna_index = fna_matrix(self.seed, o.width * o.height, o.fna_units, o.fna_fraction)
        return self._fna_index

    def codes(self, images: np.ndarray) -> np.ndarray:
        with self.timer("fna"):
            return fna_encode(images, self.fna_index, self.opts.wta)

    def descriptors(self, reference_features, query_features):
        """The FNA codes, one row per frame (written to descriptors/)."""
        return reference_features, query_features

    # model files: one .npz holding the FNA matrix, the trained weights and the config
    def save(self, path: str | Path) -> None:
        """Write the model (FNA matrix, trained weights, config, seed) to ``path`` (.npz) by the
        output rules: a new file, or (--force) one vprbench wrote; never an input or a result folder."""
        from vprbench.core.output import write_file_atomic
        from vprbench.core.result_marker import is_vprbench_npz

        arrays = {f"w_{k}": v for k, v in self.weights().items()}
        meta = json.dumps(
            {
                "written_by": "vprbench",
                "method": self.name,
                "kind": self.model_kind,
                "seed": self.seed,
                "config": self.config,
            }
        )
        write_file_atomic(
            path,
            lambda fh: np.savez(fh, fna_index=self.fna_index, meta=np.array(meta), **arrays),
            recognise=is_vprbench_npz,
            what="save_model",
        )

    def _load_file(self, path: str | Path) -> None:
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                self._fna_index = data["fna_index"]
                self._loaded = {k[2:]: data[k] for k in data.files if k.startswith("w_")}
        except (OSError, KeyError, ValueError) as exc:
            raise UserError(
                f"{self.name}: could not read model file {str(path)!r} ({exc}); "
                "give a file written with --set save_model=PATH"
            ) from None
        if meta.get("kind") != self.model_kind:
            raise UserError(
                f"{self.name}: model file {str(path)!r} holds a {meta.get('method')!r} "
                "model; load it with that method"
            )
        differ = [k for k in FNA_KEYS if meta["config"].get(k) != self.config[k]]
        if differ:
            raise UserError(
                f"{self.name}: model file {str(path)!r} was trained with other "
                f"{', '.join(differ)}; use the file's values or train again"
            )

    def after_fit(self) -> None:
        if self.opts.save_model:
            self.save(self.opts.save_model)

    def loaded_weights(self, n_ref: int) -> dict[str, np.ndarray] | None:
        """Trained weights from ``load_model`` (checked against n_ref), or None to train."""
        if not self.opts.load_model:
            return None
        self.fna_index  # noqa: B018 (reads the file)
        out_rows = self._loaded[self.output_weight_key].shape[0]
        if out_rows != n_ref:
            raise UserError(
                f"{self.name}: the model in {self.opts.load_model!r} knows {out_rows} "
                f"places, the reference has {n_ref}; train on this reference instead"
            )
        return self._loaded

    def weights(self) -> dict[str, np.ndarray]:
        raise NotImplementedError


class FlyNetSoftmax(TorchMethod):
    """FlyNet's classifier: FNA codes -> ``Linear(fna_units, N)`` (no bias) -> softmax over places.

    One class per reference frame, trained by :func:`train_fc` (``epochs`` full-batch Adam steps at
    ``lr``), or read from ``load_model``; ``save_model`` writes the model after training.
    """

    def extract(self, images, traverse, role):
        return self.codes(images)

    def fit(self, reference_features) -> None:
        loaded = self.loaded_weights(len(reference_features))
        if loaded is not None:
            self._fc = loaded["fc"].astype(np.float32)
            return
        with self.timer("train"):
            self._fc = train_fc(reference_features, self.seed, self.opts.epochs, self.opts.lr, self.device)
        self.after_fit()

    def weights(self) -> dict[str, np.ndarray]:
        return {"fc": self._fc}

    def probabilities(self, query_codes: np.ndarray) -> np.ndarray:
        """Softmax over reference places, (n_query, n_ref) float32."""
        with self.timer("fc"):
            return fc_softmax(query_codes, self._fc, self.device)

    def match(self, reference_features, query_features) -> MatchResult:
        return MatchResult.from_scores(self.probabilities(query_features))

    def model_size(self, n_ref: int) -> dict[str, int]:
        n = self.opts.fna_units
        return {
            "params": n * n_ref,
            "layers": 2,
            "neurons": n + n_ref,
            "trainable_params": n * n_ref,
            "fixed_params": 0,
        }
