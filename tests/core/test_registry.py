"""The registry: decorator, wildcard listing, entry-point discovery, and clear errors."""

import pytest

from vprbench.core import registry
from vprbench.core.errors import UserError
from vprbench.core.registry import Registry


class FakeEntryPoint:
    def __init__(self, name, value, fail=False):
        self.name, self.value, self.fail = name, value, fail

    def load(self):
        if self.fail:
            raise ImportError("no module named broken_plugin")
        import importlib

        return importlib.import_module(self.value)


def test_third_party_entry_point_registers_like_a_builtin(monkeypatch):
    registry.list_methods()  # the built-ins load into the real registry first, not into the stand-in
    reg = Registry("method", "vprbench.methods")
    monkeypatch.setattr(registry, "METHODS", reg)
    fakes = [FakeEntryPoint("toy", "plugins.toy_method"), FakeEntryPoint("broken", "x", fail=True)]
    monkeypatch.setattr(registry, "entry_points", lambda group: fakes if group == "vprbench.methods" else [])
    import sys

    sys.modules.pop("plugins.toy_method", None)
    with pytest.warns(UserWarning, match="could not load method plugin 'broken'"):
        names = reg.names()
    # the toy module registered into the global METHODS when imported: which is `reg` now
    assert "toy-identity" in names
    method = registry.get_method("toy-identity", offset=0)
    assert method.config == {"offset": 0}


def test_wildcards_unknown_names_and_duplicates():
    assert "flynet" in registry.list_methods("flynet*") or registry.list_methods("flynet*") == []
    assert all(n.startswith("flynet") for n in registry.list_methods("flynet*"))
    assert registry.list_methods("sad") == ["sad"]
    with pytest.raises(UserError, match="unknown method 'nope'; choose one of: .*sad"):
        registry.get_method("nope")
    with pytest.raises(UserError, match="unknown dataset 'nope'"):
        registry.get_dataset("nope")
    reg = Registry("method", "none")
    reg._loaded = True

    class A:
        name = "a"

    class B:
        name = "a"

    reg.register(A)
    with pytest.warns(UserWarning, match="registered twice"):
        reg.register(B)
    assert reg.get("a") is B
    with pytest.raises(TypeError, match="name"):
        reg.register(type("Nameless", (), {}))


def test_method_option_errors():
    with pytest.raises(
        UserError, match=r"has no option 'wdith' \(did you mean 'width'\?\); valid options: .*width"
    ):
        registry.get_method("sad", wdith=3)
    with pytest.raises(UserError, match="expects an integer"):
        registry.get_method("sad", width="wide")
    assert registry.get_method("sad", width=32.0).config["width"] == 32
