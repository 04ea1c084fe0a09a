"""``train.compile``: torch.compile'd training steps give the eager model's weights, deterministically."""

from __future__ import annotations

import pytest
import torch

from pipeline.errors import ConfigError
from stages.learning.train import resolve_compile
from stages.models.trainer import TrainConfig, fit
from stages.models.zoo import InputSpec, create_model

SPEC = InputSpec(channels=("gx", "gy", "magnitude"), height=32, width=32)


def _images(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Two classes told apart by the sign of the mean horizontal gradient."""
    generator = torch.Generator().manual_seed(seed)
    y = torch.randint(0, 2, (n,), generator=generator)
    x = torch.randn(n, 3, 32, 32, generator=generator) * 0.5
    x[:, 0] += (2 * y - 1)[:, None, None].float()
    return x, y


def _train(compiled: bool) -> tuple[dict, list[dict]]:
    torch.manual_seed(0)
    # No dropout: the compiled graph draws its dropout masks from a stream of its own
    model = create_model("cnn_small", num_classes=2, input_spec=SPEC, dropout=0.0)
    # batch_size 16 over 40 images: two compiled batches and one smaller, eager batch per epoch
    config = TrainConfig(epochs=2, batch_size=16, patience=5, compile=compiled)
    result = fit(model, _images(40, 0), _images(16, 1), config)
    return result.state_dict, result.history


def test_compiled_training_matches_eager_and_repeats_bit_for_bit():
    import torch._dynamo

    torch._dynamo.reset()
    torch._dynamo.utils.counters.clear()
    compiled, compiled_history = _train(True)
    assert torch._dynamo.utils.counters["stats"]["unique_graphs"] >= 1  # the compiled path really ran
    again, again_history = _train(True)
    eager, eager_history = _train(False)
    for key, value in eager.items():
        assert torch.equal(compiled[key], again[key]), key  # a rerun gives the same weights
        if value.is_floating_point():  # fused kernels round differently, by float32 ulps, not more
            assert torch.allclose(compiled[key], value, rtol=1e-3, atol=1e-4), key
    assert compiled_history == again_history
    assert [h["val_accuracy"] for h in compiled_history] == [h["val_accuracy"] for h in eager_history]


def test_auto_compiles_the_registered_models_only_on_a_cpu():
    assert resolve_compile("auto", "cnn_small", "cpu") is True  # the CI image has g++
    assert resolve_compile("auto", "unet_small", "cpu") is False
    assert resolve_compile("auto", "cnn_small", "cuda") is False
    assert resolve_compile(False, "cnn_small", "cpu") is False
    assert resolve_compile(True, "unet_small", "cpu") is True


def test_compile_without_a_cpp_compiler_is_named(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder: no g++, no clang++
    monkeypatch.delenv("CXX", raising=False)
    with pytest.raises(ConfigError, match=r"train.compile = true.*C\+\+ compiler"):
        resolve_compile(True, "cnn_small", "cpu")
    assert resolve_compile("auto", "cnn_small", "cpu") is False
