"""The training loop: mini-batches, validation every epoch, early stopping, CPU or CUDA.

It relies only on the registry's model interface (``forward``, ``kind``, ``input_spec``),
so a new architecture trains without a change here.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from rich.console import Console
from rich.progress import Progress
from torch import nn

from stages.models.auxiliary import AuxiliaryHead

IGNORE_INDEX = 255


@dataclass(frozen=True)
class TrainConfig:
    """Optimiser and stopping settings (SI-free: counts, rates)."""

    epochs: int = 20
    batch_size: int = 64
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    patience: int = 4
    seed: int = 0
    device: str = "cpu"
    class_weighting: str = "sqrt_balanced"  # none | sqrt_balanced
    flip_augment: bool = True
    precision: str = "fp32"  # fp32 | bf16 (autocast of the training forward pass; weights stay fp32)
    aux_weight: float = 1.0  # weight of the auxiliary regression loss, when fit() is given targets
    compile: bool = False  # torch.compile the full-size training batches' forward and backward
    bn_recalibration_images: int = 512  # training images of the batch-norm pass before each validation
    channels_last: bool = False  # weights and batches in NHWC memory layout: the same arithmetic, other kernels


@dataclass
class TrainResult:
    """The best epoch's weights and the per-epoch history."""

    state_dict: dict
    best_epoch: int
    history: list[dict] = field(default_factory=list)
    images_per_s: float = 0.0


def class_weights(y: torch.Tensor, num_classes: int, how: str) -> torch.Tensor | None:
    """Loss weights per class: none, or (n / (k * count))^0.5, which helps rare modes without
    letting a handful of examples dominate."""
    if how == "none":
        return None
    labels = y[y != IGNORE_INDEX].flatten()
    counts = torch.bincount(labels, minlength=num_classes).double().clamp(min=1)
    return ((counts.sum() / (num_classes * counts)) ** 0.5).float()


def flip_horizontally(x: torch.Tensor, y: torch.Tensor, channels: tuple[str, ...], kind: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Mirror images left-right. A mirrored scene is as plausible as the original; the
    horizontal gradient ``gx`` changes sign under the mirror, so it is negated."""
    x = torch.flip(x, dims=[-1])
    if "gx" in channels:
        x[:, channels.index("gx")] *= -1
    return x, (torch.flip(y, dims=[-1]) if kind == "segmenter" else y)


def autocast(device: str, precision: str) -> torch.autocast:
    """bf16 autocast on ``device`` when ``precision`` is ``"bf16"``, else a no-op context."""
    return torch.autocast(device_type=torch.device(device).type, dtype=torch.bfloat16, enabled=precision == "bf16")


def _loss(model: nn.Module, logits: torch.Tensor, y: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
    return F.cross_entropy(logits, y, weight=weights, ignore_index=IGNORE_INDEX)


def native_bf16(device: str) -> bool:
    """True when ``device`` computes bfloat16 natively (CUDA with bf16, or a CPU with AMX or
    AVX512-BF16), where bf16 autocast trains faster than fp32; elsewhere bf16 is emulated and
    slower (docs/performance.md, "Measured choices").
    """
    if device.startswith("cuda"):
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    try:
        with open("/proc/cpuinfo") as handle:
            flags = next((line for line in handle if line.startswith("flags")), "").split()
    except OSError:  # not Linux: stay with fp32
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


@torch.no_grad()
def recalibrate_batch_norm(model: nn.Module, x: torch.Tensor, batch_size: int, device: str,
                           max_images: int = 512, seed: int = 0) -> None:
    """Set every batch-norm layer's running statistics to their average over training images.

    The running averages that batch norm keeps while training trail the weights: with a
    high (one-cycle) learning rate they can be several updates out of date, and then the
    model in eval mode predicts one class for everything while it is right in train mode
    (seen on cuboid_placement_single). A pass over up
    to ``max_images`` training images (a fixed seeded sample, no augmentation) with the
    current weights and cumulative averaging ("precise BN") removes that lag.

    The pass costs about as much as training on half as many images, so the sample is kept
    small: 512 images still average each channel over millions of pixels.
    """
    norms = [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    if not norms or not len(x):
        return
    momenta = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # None: a cumulative moving average over the batches below
    model.train()
    index = torch.randperm(len(x), generator=torch.Generator().manual_seed(seed))[:max_images]
    for i in range(0, len(index), batch_size):
        model(x[index[i : i + batch_size]].to(device))
    for m, momentum in zip(norms, momenta):
        m.momentum = momentum


@torch.inference_mode()
def predict_logits(model: nn.Module, x: torch.Tensor, batch_size: int, device: str) -> torch.Tensor:
    model.eval()
    return torch.cat([model(x[i : i + batch_size].to(device)).cpu() for i in range(0, len(x), batch_size)]) if len(x) else torch.zeros(0)


def fit(model: nn.Module, train: tuple[torch.Tensor, torch.Tensor], val: tuple[torch.Tensor, torch.Tensor],
        config: TrainConfig, console: Console | None = None, aux_train: torch.Tensor | None = None) -> TrainResult:
    """Train ``model`` on ``train`` = (x, y); keep the weights of the epoch with the lowest validation loss.

    ``aux_train`` (N, k): standardised features of the training images, which a classifier
    also regresses during training (:mod:`stages.models.auxiliary`; the validation loss,
    which picks the epoch, stays the classification loss alone).
    """
    console = console or Console(stderr=True)
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    x_train, y_train = train
    x_val, y_val = val
    device = config.device
    # NHWC only changes where each value sits in memory, not what is computed (the kernels
    # sum in another order); in fp32 oneDNN's NHWC kernels train unet_small's thin layers
    # faster. Inputs stay NCHW and are converted per batch; the returned weights and model
    # are NCHW again.
    memory_format = torch.channels_last if config.channels_last else torch.contiguous_format
    model.to(device, memory_format=memory_format)
    weights = class_weights(y_train, model.num_classes, config.class_weighting)
    weights = weights.to(device) if weights is not None else None
    aux = AuxiliaryHead(model, aux_train.shape[1]).to(device) if aux_train is not None and model.kind == "classifier" else None
    trained = list(model.parameters()) + (list(aux.parameters()) if aux is not None else [])
    optimiser = torch.optim.AdamW(trained, lr=config.learning_rate, weight_decay=config.weight_decay)
    steps = max(1, int(np.ceil(len(x_train) / config.batch_size))) * config.epochs
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=config.learning_rate, total_steps=steps)
    channels = tuple(model.input_spec.channels)
    best = TrainResult(copy.deepcopy(model.state_dict()), 0)
    # Compiled for one batch shape only: the last, smaller batch of an epoch, the batch-norm
    # pass and validation run eagerly, so no shape or mode ever triggers a recompile.
    train_forward = torch.compile(model, dynamic=False) if config.compile else model
    best_loss, stale, seen, seconds = float("inf"), 0, 0, 0.0
    with Progress(console=console, transient=False) as progress:
        bar = progress.add_task(f"training {model.model_name}", total=config.epochs)
        for epoch in range(1, config.epochs + 1):
            model.train()
            started = time.perf_counter()
            order = torch.randperm(len(x_train), generator=generator)
            total = 0.0
            for i in range(0, len(order), config.batch_size):
                index = order[i : i + config.batch_size]
                # index_select gathers a fresh tensor (safe to flip in place), faster than x[index]
                xb, yb = x_train.index_select(0, index), y_train[index]
                if config.flip_augment:
                    flip = torch.rand(len(index), generator=generator) < 0.5
                    if flip.any():
                        xb[flip], flipped = flip_horizontally(xb[flip], yb[flip], channels, model.kind)
                        yb = yb.clone()
                        yb[flip] = flipped
                xb, yb = xb.to(device, memory_format=memory_format), yb.to(device)
                with autocast(device, config.precision):
                    logits = (train_forward if len(index) == config.batch_size else model)(xb)
                loss = _loss(model, logits.float(), yb, weights)
                if aux is not None:
                    loss = loss + config.aux_weight * aux.loss(aux_train[index].to(device))
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                optimiser.step()
                schedule.step()
                total += float(loss.detach()) * len(index)
            # The batch-norm pass and the validation pass run at the training precision, in
            # training-sized batches: about 2.5 s less per epoch of unet_small than fp32 in batches of 256.
            with autocast(device, config.precision):
                recalibrate_batch_norm(model, x_train, config.batch_size, device, config.bn_recalibration_images,
                                       seed=config.seed)
                seconds += time.perf_counter() - started
                seen += len(order)
                logits = predict_logits(model, x_val, config.batch_size, device).float()
            val_loss = float(_loss(model, logits, y_val, weights.cpu() if weights is not None else None)) if len(x_val) else float("nan")
            accuracy = float((logits.argmax(1) == y_val)[y_val != IGNORE_INDEX].float().mean()) if len(x_val) else float("nan")
            best.history.append({"epoch": epoch, "train_loss": round(total / max(len(order), 1), 5),
                                 "val_loss": round(val_loss, 5), "val_accuracy": round(accuracy, 5)})
            progress.update(bar, advance=1, description=f"training {model.model_name}: epoch {epoch} val loss {val_loss:.4f} acc {accuracy:.3f}")
            if val_loss < best_loss or not np.isfinite(val_loss):
                best_loss, stale = val_loss, 0
                best.state_dict, best.best_epoch = copy.deepcopy(model.state_dict()), epoch
            else:
                stale += 1
                if stale >= config.patience:
                    break
    best.images_per_s = seen / seconds if seconds else 0.0
    if aux is not None:
        aux.detach()
    best.state_dict = {key: value.contiguous() for key, value in best.state_dict.items()}
    model.to(memory_format=torch.contiguous_format)
    model.load_state_dict(best.state_dict)
    return best
