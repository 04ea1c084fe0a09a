"""Benchmark: training throughput and single-image inference of every registered model.

For each model of the registry (``outcome list``), at the default input (3 channels,
128x128): trains ``--epochs`` epochs with the ``train`` stage's trainer
(:func:`stages.models.trainer.fit`: AdamW, one-cycle schedule, flip augmentation, class
weights) on ``--images`` seeded random inputs and targets of the right shapes, on
``--threads`` CPU threads, and reports training images/s; then the median milliseconds of
one single-image forward pass on one CPU thread (as the ``evaluate`` stage measures it).
Accuracy is not measured here: the ``evaluate`` stage does that on real data. The last
line of output is one JSON object. ``--compile auto`` (as ``train.compile``) compiles the
models registered as faster so (``cnn_small``); their first epoch includes the 10 to 30 s
of compiling, so compare compiled and eager rates over several epochs (``--epochs 8
--images 4096``).

    python benchmarks/train_speed.py                       # every model, 2 threads
    python benchmarks/train_speed.py --models cnn_small --images 2048
    python benchmarks/train_speed.py --models cnn_small --epochs 8 --images 4096 --compile false
    python benchmarks/train_speed.py --models unet_small --channels-last false   # NCHW, to compare
"""

from __future__ import annotations

import argparse
import json
import os
import platform


def _data(kind: str, images: int, classes: int, size: int, seed: int):
    """Seeded random inputs in [-1, 1] and targets: a class per image or per pixel."""
    import torch

    generator = torch.Generator().manual_seed(seed)
    x = torch.rand((images, 3, size, size), generator=generator) * 2 - 1
    shape = (images,) if kind == "classifier" else (images, size, size)
    y = torch.randint(0, classes, shape, generator=generator)
    return x, y


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="*", default=None, help="registered models (default: all)")
    parser.add_argument("--images", type=int, default=1024, help="training images per epoch (default 1024)")
    parser.add_argument("--epochs", type=int, default=2, help="epochs (default 2)")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads for training (default 2: the two-core target)")
    parser.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto",
                        help="training forward pass, as train.precision (default auto)")
    parser.add_argument("--compile", choices=("auto", "true", "false"), default="auto",
                        help="torch.compile of the training steps, as train.compile (default auto: the models registered so)")
    parser.add_argument("--classes", type=int, default=5, help="classes (default 5: background, container, 3 modes)")
    parser.add_argument("--channels-last", choices=("true", "false"), default="true",
                        help="NHWC memory layout while training, as train.channels_last (default true)")
    args = parser.parse_args()

    import torch
    from rich.console import Console

    from stages.learning.evaluate import inference_ms
    from stages.learning.train import resolve_compile
    from stages.models.trainer import TrainConfig, fit, native_bf16
    from stages.models.zoo import MODELS, InputSpec, create_model

    torch.set_num_threads(args.threads)
    precision = args.precision if args.precision != "auto" else ("bf16" if native_bf16("cpu") else "fp32")
    spec = InputSpec()
    results = {}
    for name in args.models or MODELS.names():
        kind = MODELS.get(name).kind
        model = create_model(name, num_classes=args.classes, input_spec=spec)
        train = _data(kind, args.images, args.classes, spec.height, seed=0)
        val = _data(kind, max(args.images // 16, 8), args.classes, spec.height, seed=1)
        compiled = resolve_compile(args.compile if args.compile == "auto" else args.compile == "true", name, "cpu")
        config = TrainConfig(epochs=args.epochs, patience=args.epochs + 1, device="cpu", precision=precision,
                             compile=compiled, channels_last=args.channels_last == "true")
        result = fit(model, train, val, config, Console(stderr=True, quiet=True))
        results[name] = {
            "kind": kind, "compiled": compiled, "channels_last": config.channels_last,
            "parameters": sum(p.numel() for p in model.parameters()),
            "train_images_per_s": round(result.images_per_s, 1),
            "inference_ms_one_core": inference_ms(model.eval(), val[0][0], runs=50),
        }
        print(f"{name} ({kind}): {results[name]['train_images_per_s']} training images/s on {args.threads} threads, "
              f"{results[name]['inference_ms_one_core']} ms/image on one core")
    print(json.dumps({
        "input": [len(spec.channels), spec.height, spec.width], "threads": args.threads, "precision": precision, "images": args.images,
        "epochs": args.epochs, "models": results,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}",
    }))


if __name__ == "__main__":
    main()
