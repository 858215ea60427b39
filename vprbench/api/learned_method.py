"""What the learned baselines (netvlad, cosplace, eigenplaces, mixvpr) share: weights, batching, matching.

A subclass names its network (:meth:`LearnedMethod.build`), its release file
(:meth:`LearnedMethod.release_file`) and its input size; this class loads the weights strictly
(:mod:`vprbench.algorithms.weights_io`), runs batched inference under ``torch.inference_mode()``
(channels-last on request, ``threads`` torch threads), and matches L2-normalised descriptors by
cosine similarity. Without a ``weights`` option it takes the release file from the weights cache
(``vprbench weights get``) or says, in one line, which file it needs and where it is published.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from vprbench.algorithms.resize import Preprocess
from vprbench.api.descriptor_match import match_descriptor_sets, topk_of_rows
from vprbench.api.method import MatchResult, Method
from vprbench.core.errors import UserError
from vprbench.core.options import Option

#: the options every learned baseline has (each adds its architecture and input size)
LEARNED_OPTIONS: dict[str, Option] = {
    "weights": Option("", "released weights file ('' = the release file in the weights cache)"),
    "batch": Option(16, "frames per network batch", low=1, high=4096),
    "device": Option("cpu", "torch device, e.g. cpu or cuda:0"),
    "threads": Option(0, "torch CPU threads during extraction (0 = torch's default)", low=0, high=1024),
    "channels_last": Option(True, "run convolutions in channels-last memory format"),
    "interpolation": Option(
        "area", "resize filter (area ~ the authors' antialiased resize)", choices=("area", "linear", "cubic")
    ),
}


def input_size(width: int, height: int) -> dict[str, Option]:
    """The ``width`` / ``height`` options at the authors' evaluation size."""
    return {
        "width": Option(width, "network input width, pixels (aspect not kept)", low=32, high=4096),
        "height": Option(height, "network input height, pixels", low=32, high=4096),
    }


class LearnedMethod(Method):
    """Base of the learned global-descriptor baselines (not registered itself)."""

    seeded = False
    in_default_compare = False
    streams_scores = True
    #: the paper, for ``vprbench info`` and the README
    paper: ClassVar[str] = ""

    # ---- to override --------------------------------------------------------------------------

    def build(self):
        """The untrained network for the current options (a ``vpr_nets.Net``)."""
        raise NotImplementedError

    def release_file(self) -> str:
        """The authors' file name for the current options."""
        raise NotImplementedError

    def expected(self) -> str:
        """The architecture named in refusals, e.g. 'CosPlace ResNet-50 -> 2048'."""
        return self.name

    def read_weights(self, path: str, net) -> dict[str, Any]:
        """The tensors of ``path`` under the network's names (may adjust ``net``, e.g. its mean)."""
        from vprbench.algorithms.weights_io import read_state

        return read_state(path)

    # ---- shared -------------------------------------------------------------------------------

    def check_config(self) -> None:
        if self.opts.weights and not Path(self.opts.weights).is_file():
            raise UserError(
                f"{self.name}: weights file {self.opts.weights!r} (option 'weights') does not exist; "
                f"give {self.release_file()} ({self.release_url()})"
            )

    def release_url(self) -> str:
        from vprbench.data.weights import catalog

        entry = catalog().get(self.release_file())
        return entry.url if entry else "no published file for these options"

    def weights_path(self) -> str:
        """The weights file to load: the option, else the release file in the weights cache."""
        if self.opts.weights:
            return self.opts.weights
        from vprbench.data.weights import weights_dir

        cached = weights_dir() / self.release_file()
        if cached.is_file():
            return str(cached)
        from vprbench.data.weights import DEFAULT_FILES

        get = self.name if DEFAULT_FILES.get(self.name) == self.release_file() else self.release_file()
        raise UserError(
            f"{self.name} needs its weights file {self.release_file()} (published at "
            f"{self.release_url()}): `vprbench weights get {get}` or --set weights=FILE"
        )

    @functools.cached_property
    def network(self):
        """The network with its weights, in eval mode on the device (loaded on first use)."""
        import torch

        from vprbench.algorithms.weights_io import load_strict

        check_device(self.name, self.opts.device)
        path = self.weights_path()
        net = self.build()
        load_strict(net, self.read_weights(path, net), path, self.expected())
        net = net.eval().to(self.opts.device)
        if self.opts.channels_last:
            net = net.to(memory_format=torch.channels_last)
        return net

    @functools.cached_property
    def weights_sha256(self) -> str:
        from vprbench.algorithms.weights_io import sha256_file

        return sha256_file(self.weights_path())

    def setup(self) -> None:
        self.network  # noqa: B018 (load the weights, or refuse them, before any frame is decoded)
        self.weights_sha256  # noqa: B018

    def record(self) -> dict[str, Any]:
        path = str(Path(self.weights_path()).resolve())
        return {"weights_file": path, "weights_sha256": self.weights_sha256}

    def preprocess(self) -> Preprocess:
        o = self.opts
        return Preprocess(width=o.width, height=o.height, grey=False, interpolation=o.interpolation)

    def extract(self, images, traverse, role) -> np.ndarray:
        import torch

        o, net = self.opts, self.network
        previous = torch.get_num_threads()
        if o.threads:
            torch.set_num_threads(o.threads)
        out = []
        try:
            with self.timer("network"), torch.inference_mode():
                for start in range(0, len(images), o.batch):
                    chunk = np.ascontiguousarray(images[start : start + o.batch, :, :, ::-1])  # BGR -> RGB
                    x = torch.from_numpy(chunk).to(o.device).permute(0, 3, 1, 2).float().div_(255.0)
                    if o.channels_last:
                        x = x.contiguous(memory_format=torch.channels_last)
                    out.append(net(x).float().cpu())
        finally:
            torch.set_num_threads(previous)
        return torch.cat(out).numpy().astype(np.float32)

    def match(self, reference_features, query_features) -> MatchResult:
        with self.timer("difference"):  # S streamed past KEEP_SCORES_LIMIT
            return match_descriptor_sets(query_features, reference_features, "cosine")

    def topk_block(self, reference_features, query_features, rows: slice, k: int):
        """The top-K of a query block (the streamed search of :meth:`match`)."""
        return topk_of_rows(query_features, reference_features, rows, "cosine", k)

    def model_size(self, n_ref: int) -> dict[str, int]:
        import torch

        from vprbench.algorithms.vpr_nets import net_size

        with torch.device("meta"):
            return net_size(self.build())

    @classmethod
    def describe(cls) -> dict[str, Any]:
        info = super().describe()
        method = cls()
        info["paper"] = cls.paper
        info["weights_file"] = {"name": method.release_file(), "url": method.release_url()}
        return info

    @classmethod
    def tiny_config(cls) -> dict[str, Any]:
        """Small options for the conformance tests (a subclass narrows the architecture)."""
        return {"width": 64, "height": 64, "batch": 64}

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        """Seeded random weights in the published format at a small input size: for tests only."""
        config = cls.tiny_config()
        path = Path(workdir) / f"{cls.name}-random.pth"
        if not path.is_file():
            save_random(cls(**config), path)
        return {**config, "weights": str(path)}


def check_device(owner: str, device: str) -> None:
    """A torch device this machine has, else a :class:`UserError` (one line)."""
    import torch

    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise UserError(
            f"{owner}: device {device!r} is not a torch device ({exc}); use cpu or cuda:0"
        ) from None
    if dev.type == "cuda" and (
        not torch.cuda.is_available() or (dev.index or 0) >= torch.cuda.device_count()
    ):
        raise UserError(
            f"{owner}: device {device!r} is not available here (no CUDA GPU seen by torch); use cpu"
        )


def save_random(method: LearnedMethod, path: Path, seed: int = 0) -> Path:
    """Seeded random weights for ``method``'s network, saved as its authors' torch state_dict
    (random BatchNorm statistics too, so that a wrong buffer shows): never a trained network."""
    import torch

    torch.manual_seed(seed)
    net = method.build()
    state = {}
    for key, value in net.state_dict().items():
        if key.endswith("num_batches_tracked"):
            state[key] = value
        elif key.endswith("running_var"):
            state[key] = torch.rand_like(value) + 0.5
        elif key.endswith("running_mean"):
            state[key] = torch.randn_like(value) * 0.1
        else:
            state[key] = value.detach().clone()
    torch.save(state, path)
    return Path(path)


class GeMFCMethod(LearnedMethod):
    """CosPlace / EigenPlaces: a ResNet or VGG-16 backbone, GeM, a fully connected layer, L2."""

    def build(self):
        from vprbench.algorithms.vpr_nets import GeMFCNet

        return GeMFCNet(self.opts.backbone, self.opts.dim)

    def release_file(self) -> str:
        from vprbench.data.weights import cosplace_file

        return cosplace_file(self.opts.backbone, self.opts.dim, self.name)

    def expected(self) -> str:
        return f"{self.name} {self.opts.backbone} + GeM + FC to {self.opts.dim} ({self.release_file()})"

    @classmethod
    def tiny_config(cls) -> dict[str, Any]:
        return {"backbone": "resnet18", "dim": 16, "width": 32, "height": 32, "batch": 64}


def gem_fc_options(dim: int) -> dict[str, Option]:
    """The architecture options of CosPlace / EigenPlaces (every published backbone, any dim)."""
    return {
        "backbone": Option(
            "resnet50", "backbone", choices=("vgg16", "resnet18", "resnet50", "resnet101", "resnet152")
        ),
        "dim": Option(dim, "descriptor size (FC output; see vprbench weights list)", low=1, high=8192),
    }
