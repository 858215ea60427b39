"""The learned baselines (netvlad, cosplace, eigenplaces, mixvpr): layouts of the published files,
round trips through the published formats, strict refusals, provenance, and a Gardens Point run.

All weights here are RANDOMLY INITIALISED (seeded): the tests check architecture, loading and
plumbing, never recognition quality. Networks are small (32 x 32 inputs, tiny heads) except in the
layout tests, which build the full-size networks on torch's meta device (shapes only, no memory).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from vprbench.api.learned_method import save_random  # noqa: E402
from vprbench.core.errors import UserError  # noqa: E402
from vprbench.core.registry import get_method  # noqa: E402
from vprbench.data.dataset import folder_pair  # noqa: E402
from vprbench.data.weights import catalog  # noqa: E402
from vprbench.run.runner import run_method  # noqa: E402

LAYOUTS = json.loads((Path(__file__).parent / "learned_layouts" / "layouts.json").read_text())
LEARNED = ("netvlad", "cosplace", "eigenplaces", "mixvpr")
BACKBONES = {"VGG16": "vgg16", "ResNet18": "resnet18", "ResNet50": "resnet50", "ResNet101": "resnet101"}
BACKBONES["ResNet152"] = "resnet152"


pytestmark = pytest.mark.usefixtures("own_cache")


def layout(method) -> dict[str, list[int]]:
    with torch.device("meta"):
        return {k: list(v.shape) for k, v in method.build().state_dict().items()}


def tiny(name: str, **extra):
    cls = type(get_method(name))
    return cls, {**cls.tiny_config(), **extra}


def frames(n: int, size: int = 32, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, size, size, 3), dtype=np.uint8)


# ---- the published files' tensors --------------------------------------------------------------


@pytest.mark.parametrize("file", sorted(LAYOUTS["files"]))
def test_cosplace_and_eigenplaces_layouts_equal_every_published_file(file):
    backbone, dim, method = file[: -len(".pth")].split("_")
    expected = dict(map(tuple, LAYOUTS["cosplace_trunks"][backbone] + LAYOUTS["files"][file]["head"]))
    m = get_method(method, backbone=BACKBONES[backbone], dim=int(dim))
    assert m.release_file() == file
    assert layout(m) == {k: list(v) for k, v in expected.items()}


def test_the_catalog_lists_exactly_the_published_gem_fc_files():
    known = {n for n, f in catalog().items() if f.method in ("cosplace", "eigenplaces")}
    assert known == set(LAYOUTS["files"])
    assert all(f.url.startswith("https://") for f in catalog().values())


def test_netvlad_and_mixvpr_layouts_equal_the_published_files():
    assert layout(get_method("netvlad")) == {k: list(v) for k, v in LAYOUTS["netvlad_torch"]}
    assert layout(get_method("mixvpr")) == {k: list(v) for k, v in LAYOUTS["mixvpr"]}


# ---- round trips: random weights in the published formats ----------------------------------------


def reference_descriptors(net, images: np.ndarray) -> np.ndarray:
    """The writing network on the same input (RGB, [0, 1]), without vprbench's extract."""
    x = torch.from_numpy(np.ascontiguousarray(images[..., ::-1])).permute(0, 3, 1, 2).float() / 255.0
    with torch.inference_mode():
        return net.eval()(x).numpy()


@pytest.mark.slow
@pytest.mark.parametrize("name", LEARNED)
def test_round_trip_torch_format_gives_identical_descriptors(name, tmp_path):
    cls, config = tiny(name)
    path = save_random(cls(**config), tmp_path / "w.pth", seed=3)
    writer = cls(**config).build()
    writer.load_state_dict(torch.load(path, weights_only=True))
    images = frames(5)
    method = cls(**{**config, "batch": 5}, weights=str(path), channels_last=False)
    method.setup()
    got = method.extract(images, None, "reference")
    assert np.abs(got - reference_descriptors(writer, images)).max() == 0.0
    fast = cls(**{**config, "batch": 2}, weights=str(path), channels_last=True).extract(
        images, None, "reference"
    )
    np.testing.assert_allclose(fast, got, atol=1e-5)  # channels-last and batching change nothing
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, rtol=1e-5)
    other = save_random(cls(**config), tmp_path / "o.pth", seed=4)
    assert not np.allclose(cls(**config, weights=str(other)).extract(images, None, "r"), got)


@pytest.mark.slow
def test_round_trip_mixvpr_lightning_checkpoint(tmp_path):
    cls, config = tiny("mixvpr")
    plain = save_random(cls(**config), tmp_path / "plain.pth")
    state = torch.load(plain, weights_only=True)
    ckpt = tmp_path / "resnet50_MixVPR.ckpt"
    torch.save(
        {"epoch": 9, "global_step": 100, "pytorch-lightning_version": "1.9.0", "state_dict": state}, ckpt
    )
    images = frames(3)
    a = cls(**config, weights=str(plain)).extract(images, None, "r")
    b = cls(**config, weights=str(ckpt)).extract(images, None, "r")
    assert np.abs(a - b).max() == 0.0


def write_netvlad_mat(net, path: Path, mean=(122.5, 116.0, 104.25)) -> None:
    """``net``'s tensors as a MatConvNet struct in the layout hloc reads (tests/methods/learned_layouts)."""
    from scipy.io import savemat

    state = {k: v.detach().numpy().astype(np.float32) for k, v in net.state_dict().items()}
    layers = np.empty(34, dtype=object)
    for i in range(34):
        layers[i] = {"name": f"layer{i}", "weights": np.empty(0, dtype=object)}
    for i, _, _ in LAYOUTS["netvlad_mat_layers"][:13]:
        cell = np.empty(2, dtype=object)
        cell[0] = state[f"backbone.{i}.weight"].transpose(2, 3, 1, 0)  # OUT x IN x S x S -> S x S x IN x OUT
        cell[1] = state[f"backbone.{i}.bias"]
        layers[i]["weights"] = cell
    vlad = np.empty(2, dtype=object)
    vlad[0] = state["netvlad.score_proj.weight"][:, :, 0].T  # D x K
    vlad[1] = -state["netvlad.centers"]  # stored negated
    layers[30]["weights"] = vlad
    white = np.empty(2, dtype=object)
    white[0] = state["whiten.weight"].T[None, None]  # 1 x 1 x IN x OUT
    white[1] = state["whiten.bias"]
    layers[33]["weights"] = white
    image = np.tile(np.array(mean, dtype=np.float32), (4, 4, 1))  # an H x W x 3 average image
    savemat(str(path), {"net": {"layers": layers, "meta": {"normalization": {"averageImage": image}}}})


@pytest.mark.slow
def test_round_trip_netvlad_matconvnet_struct(tmp_path):
    cls, config = tiny("netvlad")
    pth = save_random(cls(**config), tmp_path / "w.pth", seed=5)
    writer = cls(**config).build()
    writer.load_state_dict(torch.load(pth, weights_only=True))
    writer.set_mean((122.5, 116.0, 104.25))
    write_netvlad_mat(writer, tmp_path / "Pitts30K_struct.mat")
    images = frames(4)
    method = cls(**{**config, "batch": 4}, weights=str(tmp_path / "Pitts30K_struct.mat"), channels_last=False)
    got = method.extract(images, None, "r")
    assert method.network.mean == writer.mean
    assert np.abs(got - reference_descriptors(writer, images)).max() == 0.0
    raw = cls(**{**config, "whiten_dim": 0}, weights=str(tmp_path / "Pitts30K_struct.mat"))
    x = torch.from_numpy(np.ascontiguousarray(images[..., ::-1])).permute(0, 3, 1, 2).float() / 255.0
    with torch.inference_mode():
        feats = torch.nn.functional.normalize(writer.backbone(writer.normalise(x)).flatten(2), dim=1)
        unwhitened = writer.netvlad(feats).numpy()
    np.testing.assert_allclose(raw.extract(images, None, "r"), unwhitened, atol=1e-5)  # whiten_dim=0
    # a torch file carries the mean as preprocess.mean
    state = torch.load(pth, weights_only=True) | {"preprocess.mean": torch.tensor([122.5, 116.0, 104.25])}
    torch.save(state, tmp_path / "with_mean.pth")
    again = cls(**{**config, "batch": 4}, weights=str(tmp_path / "with_mean.pth"), channels_last=False)
    assert np.abs(again.extract(images, None, "r") - got).max() == 0.0


# ---- refusals -------------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_wrong_file_is_refused_in_one_line(tmp_path):
    cls, config = tiny("cosplace")
    r18 = save_random(cls(**config), tmp_path / "ResNet18_16_cosplace.pth")
    with pytest.raises(UserError) as err:
        cls(**{**config, "dim": 32}, weights=str(r18)).setup()
    text = str(err.value)
    assert "\n" not in text and "ResNet18_16_cosplace.pth" in text and "FC to 32" in text
    assert "wrong shape: aggregation.3.weight (16, 512) != (32, 512)" in text
    with pytest.raises(UserError, match=r"does not fit .*missing: backbone\.4\.0\.conv3\.weight"):
        cls(**{**config, "backbone": "resnet50"}, weights=str(r18)).setup()
    with pytest.raises(
        UserError,
        match=r"does not fit NetVLAD VGG-16 .*missing: backbone\.0\.bias.*wrong shape: backbone\.0\.weight",
    ):
        get_method("netvlad", **tiny("netvlad")[1], weights=str(r18)).setup()
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="could not read .*junk.pth"):
        cls(**config, weights=str(tmp_path / "junk.pth")).setup()
    (tmp_path / "junk.mat").write_bytes(b"not a mat file")
    with pytest.raises(UserError, match="could not read .*as a MATLAB file"):
        get_method("netvlad", weights=str(tmp_path / "junk.mat")).setup()
    with pytest.raises(UserError, match="option 'weights'.*does not exist.*ResNet50_2048_cosplace.pth"):
        get_method("cosplace", weights=str(tmp_path / "missing.pth"))
    with pytest.raises(UserError, match="multiples of 16"):
        get_method("mixvpr", width=330)
    with pytest.raises(UserError, match="device 'gpu0' is not a torch device"):
        cls(**config, weights=str(r18), device="gpu0").setup()
    if not torch.cuda.is_available():
        with pytest.raises(UserError, match="device 'cuda' is not available here"):
            cls(**config, weights=str(r18), device="cuda").setup()
    from scipy.io import savemat

    savemat(str(tmp_path / "other.mat"), {"net": {"layers": np.zeros(3)}})
    with pytest.raises(UserError, match="not a MatConvNet NetVLAD struct as hloc reads it"):
        get_method("netvlad", weights=str(tmp_path / "other.mat")).setup()


@pytest.mark.parametrize("name", LEARNED)
def test_without_weights_the_method_names_its_file_and_url(name):
    method = get_method(name)
    with pytest.raises(UserError) as err:
        method.setup()
    text = str(err.value)
    entry = catalog()[method.release_file()]
    assert "\n" not in text and entry.name in text and entry.url in text and "vprbench weights get" in text
    info = type(method).describe()
    assert info["weights_file"] == {"name": entry.name, "url": entry.url} and info["paper"]


@pytest.mark.slow
def test_the_weights_cache_is_used_when_no_file_is_given(tmp_path):
    from vprbench.data.weights import weights_dir

    cls, config = tiny("cosplace")
    folder = weights_dir()
    folder.mkdir(parents=True)
    save_random(cls(**config), folder / "ResNet18_16_cosplace.pth")
    method = cls(**config)
    method.setup()
    assert method.weights_path() == str(folder / "ResNet18_16_cosplace.pth")


# ---- runs -----------------------------------------------------------------------------------------


@pytest.mark.slow
def test_config_records_the_weights_sha256_and_model_size_counts_the_network(tiny_folders, tmp_path):
    from vprbench.run.writer import run_config

    cls, config = tiny("eigenplaces")
    path = save_random(cls(**config), tmp_path / "w.pth")
    run = run_method(
        "eigenplaces", {**config, "weights": str(path)}, folder_pair(*tiny_folders, tolerance=0), warmup=0
    )
    method = run_config(run)["method"]
    assert method["weights_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert method["weights_file"] == str(path.resolve())
    params = sum(
        v.numel()
        for k, v in torch.load(path, weights_only=True).items()
        if "running" not in k and "num_b" not in k
    )
    assert run.model["params"] == params
    assert run.timing["extract_per_frame_s"] > 0 and "extract/network" in run.timing["stages"]


@pytest.mark.slow
@pytest.mark.parametrize("name", LEARNED)
def test_runs_on_gardens_point_from_a_published_format_file(name, gardens, tmp_path):
    for role, folder in (("ref", "day_right"), ("query", "night_right")):
        (tmp_path / role).mkdir()
        for image in sorted((gardens / folder).iterdir())[:60:10]:
            (tmp_path / role / image.name).symlink_to(image)
    cls, config = tiny(name)
    path = tmp_path / cls().release_file()
    if name == "netvlad":  # hloc's MATLAB struct
        net = cls(**config).build()
        net.load_state_dict(torch.load(save_random(cls(**config), tmp_path / "w.pth"), weights_only=True))
        write_netvlad_mat(net, path)
    else:
        save_random(cls(**config), path)
    run = run_method(
        name, {**config, "weights": str(path)}, folder_pair(tmp_path / "ref", tmp_path / "query", 0), warmup=0
    )
    assert run.result.best.shape == (6,) and run.result.scores.shape == (6, 6)
    assert 0.0 <= run.metrics["recall_at_1"] <= 1.0
