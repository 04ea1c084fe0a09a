"""``train.channels_last``: NHWC training computes what NCHW training does, and hands back NCHW weights."""

from __future__ import annotations

import pytest
import torch

from stages.learning.train import resolve_channels_last
from stages.models.trainer import TrainConfig, fit
from stages.models.zoo import InputSpec, create_model

SPEC = InputSpec(channels=("gx", "gy", "magnitude"), height=32, width=32)


def _images(n: int, seed: int, kind: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs whose first channel's sign gives the class, per image or per pixel."""
    generator = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 3, 32, 32, generator=generator)
    y = (x[:, 0] > 0).long() if kind == "segmenter" else (x[:, 0].mean((1, 2)) > 0).long()
    return x, y


def _model(name: str):
    """The model without dropout: each forward pass would draw other masks."""
    return create_model(name, num_classes=2, input_spec=SPEC, **({"dropout": 0.0} if name == "cnn_small" else {}))


def _train(name: str, channels_last: bool):
    torch.manual_seed(0)
    model = _model(name)
    config = TrainConfig(epochs=2, batch_size=16, patience=5, channels_last=channels_last)
    result = fit(model, _images(40, 0, model.kind), _images(16, 1, model.kind), config)
    return model, result


@pytest.mark.parametrize("name", ["unet_small", "cnn_small"])
def test_channels_last_gradients_match_nchw(name):
    torch.manual_seed(0)
    nchw, nhwc = _model(name), _model(name)
    nhwc.load_state_dict(nchw.state_dict())
    nhwc.to(memory_format=torch.channels_last)
    x, y = _images(8, 0, nchw.kind)
    for model, batch in ((nchw, x), (nhwc, x.contiguous(memory_format=torch.channels_last))):
        torch.nn.functional.cross_entropy(model.train()(batch), y).backward()
    for (key, a), b in zip(nchw.named_parameters(), nhwc.parameters()):
        # other kernels sum in another order: float32 rounding, not more
        assert torch.allclose(b.grad, a.grad, rtol=1e-3, atol=1e-6), key


@pytest.mark.parametrize("name", ["unet_small", "cnn_small"])
def test_channels_last_training_tracks_nchw_and_returns_nchw_weights(name):
    nhwc_model, nhwc = _train(name, channels_last=True)
    _, nchw = _train(name, channels_last=False)
    for key, value in nhwc.state_dict.items():
        assert value.is_contiguous(), key  # checkpoints stay in the usual layout
    # Adam turns rounding-level gradient differences of near-zero entries into whole steps,
    # so the runs are compared by their losses, which agree to a fraction of a percent.
    for a, b in zip(nhwc.history, nchw.history):
        assert a["train_loss"] == pytest.approx(b["train_loss"], rel=5e-3)
        assert a["val_loss"] == pytest.approx(b["val_loss"], rel=5e-3)
    weight = next(p for p in nhwc_model.parameters() if p.dim() == 4)
    assert weight.is_contiguous() and not weight.is_contiguous(memory_format=torch.channels_last)


def test_auto_trains_the_registered_models_nhwc_in_fp32_on_a_cpu_only():
    assert resolve_channels_last("auto", "unet_small", "fp32", "cpu") is True
    assert resolve_channels_last("auto", "cnn_small", "fp32", "cpu") is False
    assert resolve_channels_last("auto", "unet_small", "bf16", "cpu") is False  # measured slower so under bf16
    assert resolve_channels_last("auto", "unet_small", "fp32", "cuda") is False
    assert resolve_channels_last(True, "cnn_small", "bf16", "cpu") is True
    assert resolve_channels_last(False, "unet_small", "fp32", "cpu") is False
