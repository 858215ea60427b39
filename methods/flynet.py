"""The FlyNet family (Chancán et al., RA-L 2020): FNA, FlyNet, FlyNet+SeqSLAM and FlyNet+RNN.

FlyNet+CANN lives in ``flynet_cann.py``. Torch is imported inside functions only.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.errors import UserError
from vprbench.images import Preprocess
from vprbench.method import MatchResult, Method
from vprbench.registry import register_method
from vprbench.algorithms.seqsearch import SEQSLAM_DEFAULTS

#: a fixed salt so the FNA matrix and the weight initialisation draw from different streams
_FNA_SALT = 0x464E41


# ---- the FlyNet algorithm (FNA) ------------------------------------------------------------------

def fna_matrix(seed: int, m: int = 2048, n: int = 64, fraction: float = 0.1) -> np.ndarray:
    """The binary sparse random matrix W (n x m) of Algorithm 1, as sorted input indices (n, k).

    Output j sums exactly ``k = int(fraction * m)`` inputs (204 of 2048), drawn without
    replacement independently for each output, from ``numpy.random.default_rng([seed, salt])``.
    """
    k = int(fraction * m)
    if not 1 <= k <= m:
        raise UserError(f"flynet: fna_fraction x {m} inputs must give 1..{m} connections, got {k}")
    rng = np.random.default_rng([int(seed), _FNA_SALT])
    return np.sort(np.stack([rng.choice(m, size=k, replace=False) for _ in range(n)]), axis=1)


def fna_dense(index: np.ndarray, m: int) -> np.ndarray:
    """W as a dense float32 (m, n) 0/1 matrix, for ``x @ W``."""
    n = index.shape[0]
    w = np.zeros((m, n), dtype=np.float32)
    w[index, np.arange(n)[:, None]] = 1.0
    return w


def fna_encode(images: np.ndarray, index: np.ndarray, wta: float = 0.5) -> np.ndarray:
    """FNA codes (N, n) uint8: y = Wx, then winner-take-all sets exactly the top ``wta`` share to 1.

    ``images`` are uint8 (N, H, W) grey frames. The paper scales them to [0, 1]; the sums are taken
    on the 0..255 values, which is the same code (a positive scale keeps the order) and exact in
    float32. Ties at the WTA threshold go to the lower unit index, so exactly
    ``int(wta * n)`` units fire (the public code's ``>=`` can fire more).
    """
    x = np.asarray(images).reshape(len(images), -1).astype(np.float32)
    m = x.shape[1]
    if index.size and index.max() >= m:
        raise UserError(f"flynet: the FNA matrix expects {index.max() + 1}+ pixels per frame, got {m}")
    y = x @ fna_dense(index, m)
    n = y.shape[1]
    winners = int(wta * n)
    code = np.zeros(y.shape, dtype=np.uint8)
    if winners > 0:
        top = np.argsort(-y, axis=1, kind="stable")[:, :winners]
        np.put_along_axis(code, top, 1, axis=1)
    return code


# ---- shared torch plumbing -----------------------------------------------------------------------

class TorchMethod(Method):
    """Config checks shared by the torch methods: ``device`` and the model file options."""

    def check_config(self) -> None:
        c = self.config
        device = str(c.get("device", "cpu"))
        if not (device == "cpu" or device.startswith("cuda")):
            raise UserError(f"{self.name}: device must be 'cpu' or 'cuda[:N]', got {device!r}")
        if device.startswith("cuda"):
            import torch

            if not torch.cuda.is_available():
                raise UserError(f"{self.name}: device {device!r} asked for, but torch sees no GPU; "
                                "use --device cpu")
        if c["epochs"] < 0:
            raise UserError(f"{self.name}: epochs must be >= 0, got {c['epochs']}")
        if not c["lr"] > 0:
            raise UserError(f"{self.name}: lr must be > 0, got {c['lr']}")
        if not 0 < c["wta"] <= 1:
            raise UserError(f"{self.name}: wta must be in (0, 1], got {c['wta']}")
        if c["fna_units"] < 1:
            raise UserError(f"{self.name}: fna_units must be >= 1, got {c['fna_units']}")

    @property
    def device(self):
        import torch

        return torch.device(self.config.get("device", "cpu"))

    def preprocess(self) -> Preprocess:
        c = self.config
        return Preprocess(width=c["width"], height=c["height"], grey=True, interpolation=c["interpolation"])

    # the FNA matrix: drawn from the seed, or read from ``load_model`` before the first frame
    @property
    def fna_index(self) -> np.ndarray:
        if getattr(self, "_fna_index", None) is None:
            if self.config.get("load_model"):
                self._load_file(self.config["load_model"])
            else:
                c = self.config
                self._fna_index = fna_matrix(self.seed, c["width"] * c["height"], c["fna_units"],
                                             c["fna_fraction"])
        return self._fna_index

    def codes(self, images: np.ndarray) -> np.ndarray:
        with self.timer("fna"):
            return fna_encode(images, self.fna_index, self.config["wta"])

    # model files: one .npz holding the FNA matrix, the trained weights and the config
    def save(self, path: str | Path) -> None:
        """Write the model (FNA matrix, trained weights, config, seed) to ``path`` (.npz)."""
        arrays = {f"w_{k}": v for k, v in self.weights().items()}
        meta = json.dumps({"method": self.name, "kind": self.model_kind, "seed": self.seed,
                           "config": self.config})
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, fna_index=self.fna_index, meta=np.array(meta), **arrays)
        tmp.replace(path)

    def _load_file(self, path: str | Path) -> None:
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                self._fna_index = data["fna_index"]
                self._loaded = {k[2:]: data[k] for k in data.files if k.startswith("w_")}
        except (OSError, KeyError, ValueError) as exc:
            raise UserError(f"{self.name}: could not read model file {str(path)!r} ({exc}); "
                            "give a file written with --set save_model=PATH") from None
        if meta.get("kind") != self.model_kind:
            raise UserError(f"{self.name}: model file {str(path)!r} holds a {meta.get('method')!r} "
                            "model; load it with that method")
        differ = [k for k in FNA_KEYS if meta["config"].get(k) != self.config[k]]
        if differ:
            raise UserError(f"{self.name}: model file {str(path)!r} was trained with other "
                            f"{', '.join(differ)}; use the file's values or train again")

    def after_fit(self) -> None:
        if self.config.get("save_model"):
            self.save(self.config["save_model"])

    def loaded_weights(self, n_ref: int) -> dict[str, np.ndarray] | None:
        """Trained weights from ``load_model`` (checked against n_ref), or None to train."""
        if not self.config.get("load_model"):
            return None
        self.fna_index  # noqa: B018 (reads the file)
        out_rows = self._loaded[self.output_weight_key].shape[0]
        if out_rows != n_ref:
            raise UserError(f"{self.name}: the model in {self.config['load_model']!r} knows {out_rows} "
                            f"places, the reference has {n_ref}; train on this reference instead")
        return self._loaded

    output_weight_key = "fc"
    #: which model files fit: flynet, flynet+seqslam and flynet+cann share FlyNet's
    model_kind = "flynet"

    def weights(self) -> dict[str, np.ndarray]:
        raise NotImplementedError


#: options a loaded model must have been trained with
FNA_KEYS = ("width", "height", "interpolation", "fna_units", "fna_fraction", "wta")
FNA_DEFAULTS: dict[str, Any] = {"width": 64, "height": 32, "interpolation": "area", "fna_units": 64,
                                "fna_fraction": 0.1, "wta": 0.5, "epochs": 200, "lr": 0.001,
                                "device": "cpu", "save_model": "", "load_model": ""}


def _adam_full_batch(params, loss_fn, epochs: int, lr: float) -> None:
    import torch

    opt = torch.optim.Adam(params, lr=lr)
    for _ in range(epochs):
        opt.zero_grad(set_to_none=True)
        loss = loss_fn()
        loss.backward()
        opt.step()


# ---- FlyNet --------------------------------------------------------------------------------------

@register_method
class FlyNet(TorchMethod):
    """FlyNet: FNA (2048 -> 64, binary, top-50% WTA) and an FC softmax layer, one unit per place.

    Frames: grey, 64 x 32 (w x h), INTER_AREA, pixels in [0, 1]. FNA: each of ``fna_units`` (64)
    outputs sums exactly ``int(fna_fraction * 2048)`` = 204 inputs drawn without replacement
    (seeded from the method seed; the matrix is saved with the model); WTA keeps exactly the top
    ``wta`` = 50% as a binary code (ties to the lower unit). FC: ``Linear(64, N)`` without bias
    (64k parameters for N = 1 000, as Table I), initialised uniform(+-1/8) from a torch Generator
    seeded by the method seed; trained with Adam (``lr`` 0.001) and cross-entropy, one class per
    reference frame, full batch, ``epochs`` (200) steps. S = the query's softmax over places; the
    confidence is its largest probability. ``save_model=PATH`` writes the model after training;
    ``load_model=PATH`` reads one instead of training (same reference length).
    """

    name = "flynet"
    summary = "FNA (2048->64 sparse binary, WTA 50%) + trained FC softmax, single frame"
    default_config = dict(FNA_DEFAULTS)

    @classmethod
    def conformance_config(cls, workdir, pair) -> dict[str, Any]:
        """128 FNA units: with the paper's 64, seed 0 maps a few near-duplicate Nordland summer
        frames (32-37, 47-48; 6-8 grey levels apart) to the same binary code, which no classifier
        can then tell apart, so query = reference cannot be exact for them."""
        return {"fna_units": 128}

    def extract(self, images, traverse, role):
        return self.codes(images)

    def fit(self, reference_features) -> None:
        n_ref = len(reference_features)
        loaded = self.loaded_weights(n_ref)
        if loaded is not None:
            self._fc = loaded["fc"].astype(np.float32)
            return
        with self.timer("train"):
            self._fc = train_fc(reference_features, self.seed, self.config["epochs"], self.config["lr"],
                                self.device)
        self.after_fit()

    def weights(self) -> dict[str, np.ndarray]:
        return {"fc": self._fc}

    def probabilities(self, query_codes: np.ndarray) -> np.ndarray:
        """Softmax over reference places, (n_query, n_ref) float32."""
        import torch

        with self.timer("fc"), torch.no_grad():
            q = torch.from_numpy(query_codes.astype(np.float32)).to(self.device)
            w = torch.from_numpy(self._fc).to(self.device)
            return torch.softmax(q @ w.T, dim=1).cpu().numpy()

    def match(self, reference_features, query_features) -> MatchResult:
        return MatchResult.from_scores(self.probabilities(query_features))

    def model_size(self, n_ref: int) -> dict[str, int]:
        n = self.config["fna_units"]
        return {"params": n * n_ref, "layers": 2, "neurons": n + n_ref,
                "trainable_params": n * n_ref, "fixed_params": 0}


def train_fc(codes: np.ndarray, seed: int, epochs: int, lr: float, device) -> np.ndarray:
    """Train ``Linear(n, N, bias=False)`` on one code per class; returns the (N, n) weights."""
    import torch

    gen = torch.Generator().manual_seed(int(seed))
    n_ref, n = codes.shape
    bound = 1.0 / np.sqrt(n)
    weight = torch.empty(n_ref, n).uniform_(-bound, bound, generator=gen).to(device).requires_grad_()
    x = torch.from_numpy(codes.astype(np.float32)).to(device)
    labels = torch.arange(n_ref, device=device)
    loss = torch.nn.CrossEntropyLoss()
    _adam_full_batch([weight], lambda: loss(x @ weight.T, labels), epochs, lr)
    return weight.detach().cpu().numpy()


# ---- FlyNet + SeqSLAM ----------------------------------------------------------------------------

@register_method
class FlyNetSeqSLAM(FlyNet):
    """FlyNet's scores through the SeqSLAM back end (``vprbench.algorithms.seqsearch``), ds = 20 as the paper.

    The difference matrix SeqSLAM needs (lower = more similar) is ``-log p`` of FlyNet's softmax
    (``difference=neglog``, the default: sums along a trajectory are then sums of log-likelihoods)
    or ``1 - p`` (``difference=one_minus``). The SeqSLAM options (``ds``, ``vmin``, ``vmax``,
    ``vstep``, ``R``, ``Rwindow``) are the back end's, with ds = 20; match and confidence are the
    back end's (queries within ds/2 of either end are left unmatched).

    Velocities searched: SeqSLAM's, forward only, ``vmin``..``vmax`` (0.8 to 1.2 places per query);
    pauses, other speeds and a reversed query fall outside them and score low.
    """

    name = "flynet+seqslam"
    summary = "FlyNet softmax scores through SeqSLAM sequence search (ds=20)"
    sequential = True
    front_end = "flynet"

    default_config = {**FNA_DEFAULTS, "difference": "neglog", **SEQSLAM_DEFAULTS, "ds": 20}

    def check_config(self) -> None:
        super().check_config()
        if self.config["difference"] not in ("neglog", "one_minus"):
            raise UserError(f"{self.name}: difference must be 'neglog' or 'one_minus', "
                            f"got {self.config['difference']!r}")
        from vprbench.algorithms.seqsearch import seqslam_options

        seqslam_options(**self._seq_options())

    def _seq_options(self) -> dict[str, Any]:
        return {k: self.config[k] for k in SEQSLAM_DEFAULTS}

    def _shape_options(self) -> dict[str, Any]:
        return {k: v for k, v in self._seq_options().items() if k not in ("ds", "block")}

    def min_length(self) -> int:
        from vprbench.algorithms.seqsearch import seqslam_min_length

        return seqslam_min_length(self.config["ds"], **self._shape_options())

    def max_unmatched(self, n_query: int) -> int:
        from vprbench.algorithms.seqsearch import seqslam_unmatched

        return seqslam_unmatched(n_query, self.config["ds"], **self._shape_options())

    def match(self, reference_features, query_features) -> MatchResult:
        from vprbench.algorithms.seqsearch import seqslam_match

        p = self.probabilities(query_features).astype(np.float64)
        if self.config["difference"] == "neglog":
            difference = -np.log(np.maximum(p, np.finfo(np.float64).tiny))
        else:
            difference = 1.0 - p
        with self.timer("seqslam"):
            return seqslam_match(difference, timer=self.timer, **self._seq_options())


# ---- FlyNet + RNN --------------------------------------------------------------------------------

@register_method
class FlyNetRNN(TorchMethod):
    """FlyNet+RNN: FNA -> FC(F) -> vanilla RNN (512, tanh) over a window -> FC(N) softmax.

    The FNA is FlyNet's (same options). ``fc_units`` F: 0 (default) = one unit per reference place
    (1 000 for the paper's N = 1 000, Table I); the FC output is linear (no activation) into
    ``torch.nn.RNN(F, rnn_units)``. Query t is classified from the window of ``window`` (10)
    consecutive frames ending at t (causal; the first frames are padded by repeating frame 0), from
    the RNN's last hidden state. Training: every reference place t is one class, its input the
    reference window ending at t; all N windows as one full batch, Adam (``lr`` 0.001),
    cross-entropy, ``epochs`` (200) steps, end to end (FC, RNN and output FC). Weights are
    initialised with torch's defaults under ``torch.manual_seed(seed)`` inside
    ``torch.random.fork_rng`` (the global RNG is left as it was). S = softmax; confidence = max.

    Velocities: none searched. The RNN learns reference windows at one place per frame; a query
    at another speed, pausing or reversed shows it windows it was never trained on.
    """

    name = "flynet+rnn"
    summary = "FNA + FC + vanilla RNN(512) over a window of frames + FC softmax"
    sequential = True
    front_end = "flynet"
    default_config = {**FNA_DEFAULTS, "fc_units": 0, "rnn_units": 512, "window": 10}
    output_weight_key = "out.weight"
    model_kind = "flynet+rnn"

    def check_config(self) -> None:
        super().check_config()
        for key in ("rnn_units", "window"):
            if self.config[key] < 1:
                raise UserError(f"{self.name}: {key} must be >= 1, got {self.config[key]}")
        if self.config["fc_units"] < 0:
            raise UserError(f"{self.name}: fc_units must be >= 0 (0 = one per place), "
                            f"got {self.config['fc_units']}")

    def _fc_units(self, n_ref: int) -> int:
        return self.config["fc_units"] or n_ref

    def extract(self, images, traverse, role):
        return self.codes(images)

    def _build(self, n_ref: int):
        import torch
        from torch import nn

        class Net(nn.Module):
            def __init__(self, n_in: int, fc: int, hidden: int, n_out: int) -> None:
                super().__init__()
                self.fc = nn.Linear(n_in, fc, bias=False)
                self.rnn = nn.RNN(fc, hidden, nonlinearity="tanh", batch_first=True)
                self.out = nn.Linear(hidden, n_out)

            def forward(self, x):
                # FC has no activation or bias, so rnn(fc(x)) = tanh(x (W_ih W_fc)^T + ...): the same
                # function and gradients, with the 1000-wide product taken once per step, not per frame
                r = self.rnn
                u = x @ (r.weight_ih_l0 @ self.fc.weight).T + (r.bias_ih_l0 + r.bias_hh_l0)
                h = torch.tanh(u[:, 0])
                for t in range(1, u.shape[1]):
                    h = torch.tanh(u[:, t] + h @ r.weight_hh_l0.T)
                return self.out(h)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            net = Net(self.config["fna_units"], self._fc_units(n_ref), self.config["rnn_units"], n_ref)
        return net.to(self.device)

    def windows(self, codes: np.ndarray):
        """(N, window, n) float tensor: row t holds frames t-window+1 .. t, edge-padded at the start."""
        import torch

        L = self.config["window"]
        idx = np.maximum(np.arange(len(codes))[:, None] - np.arange(L - 1, -1, -1)[None, :], 0)
        return torch.from_numpy(codes[idx].astype(np.float32)).to(self.device)

    def fit(self, reference_features) -> None:
        import torch

        n_ref = len(reference_features)
        self._net = self._build(n_ref)
        loaded = self.loaded_weights(n_ref)
        if loaded is not None:
            self._net.load_state_dict({k: torch.from_numpy(v) for k, v in loaded.items()})
            return
        with self.timer("train"):
            x = self.windows(reference_features)
            labels = torch.arange(n_ref, device=self.device)
            loss = torch.nn.CrossEntropyLoss()
            self._net.train()
            _adam_full_batch(self._net.parameters(), lambda: loss(self._net(x), labels),
                             self.config["epochs"], self.config["lr"])
        self.after_fit()

    def weights(self) -> dict[str, np.ndarray]:
        return {k: v.detach().cpu().numpy() for k, v in self._net.state_dict().items()}

    def match(self, reference_features, query_features) -> MatchResult:
        import torch

        self._net.eval()
        with self.timer("rnn"), torch.no_grad():
            logits = torch.cat([self._net(chunk) for chunk in self.windows(query_features).split(1024)])
            probs = torch.softmax(logits, dim=1).cpu().numpy()
        return MatchResult.from_scores(probs)

    def model_size(self, n_ref: int) -> dict[str, int]:
        n, f, h = self.config["fna_units"], self._fc_units(n_ref), self.config["rnn_units"]
        params = n * f + (f * h + h * h + 2 * h) + (h * n_ref + n_ref)
        return {"params": params, "layers": 4, "neurons": n + f + h + n_ref,
                "trainable_params": params, "fixed_params": 0}
