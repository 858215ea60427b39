"""A robustness sweep counts each pair's query on the pair the sweep builds anyway: the offset
condition is a quarter of ``len(pair.query)`` (after the pair's own resampling), the spec's checks
build each distinct pair once for the whole command, and no image is decoded to count."""

from __future__ import annotations

from pathlib import Path

import vprbench.data.pairing as pairing
import vprbench.data.traverse as traverse
import vprbench.datasets.synthetic as synthetic
from vprbench.cli.sweep import check_pairs
from vprbench.sweep import worker
from vprbench.sweep.engine import resolve_sizes
from vprbench.sweep.spec_parse import parse_spec


def _counted(monkeypatch) -> dict[str, int]:
    """Calls of the pair builder and of the image decoders, from a fresh per-process pair cache."""
    calls = {"pairs": 0, "decoded": 0}

    def counting(real, key):
        def call(*args, **kwargs):
            calls[key] += 1
            return real(*args, **kwargs)

        return call

    monkeypatch.setattr(pairing, "resolve_pair", counting(pairing.resolve_pair, "pairs"))
    monkeypatch.setattr(traverse, "read_image", counting(traverse.read_image, "decoded"))
    monkeypatch.setattr(synthetic, "render", counting(synthetic.render, "decoded"))
    worker._pair.cache_clear()
    return calls


def _robust_spec(pairs: list[dict]):
    data = {"sweep": {"robustness": True}, "method": [{"name": "sad"}], "pair": pairs}
    return parse_spec(data, Path.cwd())


def _offsets(spec) -> dict[str, int]:
    """The offset condition's offset, by the original pair's name."""
    offset = [p for p in spec.pairs if "offset" in dict(p.condition.options)]
    return {p.name.split(" [")[0]: dict(p.condition.options)["offset"] for p in offset}


def _check(spec, calls: dict[str, int], distinct: int) -> None:
    originals = [p for p in spec.pairs if not p.condition.options]
    assert len(originals) == distinct and len(spec.pairs) == 7 * distinct
    for pair in originals:
        n = len(worker.resolved_pair(pair.resolve_args()).query)
        assert _offsets(spec)[pair.name] == max(1, n // 4)
    check_pairs(spec)
    resolve_sizes(spec)
    assert calls == {"pairs": distinct, "decoded": 0}


def test_synthetic_pairs_are_counted_on_the_pair_built_once(monkeypatch) -> None:
    calls = _counted(monkeypatch)
    spec = _robust_spec(
        [
            {"dataset": "synthetic", "options": {"n": 20}},
            {"dataset": "synthetic", "name": "fast", "options": {"n": 20, "speed": 2}},
        ]
    )
    assert _offsets(spec) == {"synthetic:reference->query[n=20]": 5, "fast": 2}  # 20 and 10 queries
    _check(spec, calls, 2)


def test_gardens_point_is_counted_on_the_pair_built_once(monkeypatch, gardens: Path) -> None:
    calls = _counted(monkeypatch)
    spec = _robust_spec([{"dataset": "gardens-point", "root": str(gardens)}])
    assert list(_offsets(spec).values()) == [50]  # 200 queries
    _check(spec, calls, 1)
