"""Parameters of the learning stages: the ``train`` and ``evaluate`` sections of ``params.yaml``."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from pipeline.params import Section
from stages.depth.shifts import (
    CLEAN,
    CalibrationShift,
    CameraMotionShift,
    ContainerPoseShift,
    IntrinsicsShift,
    NoiseShift,
    OccluderShift,
    Shift,
)
from stages.depth.sobel import SOBEL_INPUT, Channel

DEFAULT_SHIFTS: dict[str, Shift] = {
    "calibration": CalibrationShift(),
    "khoshelham_elberink": NoiseShift(recipe="khoshelham_elberink"),
    "fankhauser_tof": NoiseShift(recipe="fankhauser_tof"),
    "camera_motion": CameraMotionShift(),
    "arm_in_view": OccluderShift(),
    "container_pose": ContainerPoseShift(),
    "intrinsics": IntrinsicsShift(),
}


class ModelVariant(Section):
    """One entry of ``train.variants``: another model of a task."""

    task: str = Field(description="the task whose preprocessed images it learns")
    model: str = Field(description="registered model name (outcome list)")
    channels: tuple[Channel, ...] = Field(SOBEL_INPUT, description="input channels, a subset of the task's preprocessed ones")
    model_kwargs: dict[str, Any] = Field({}, description="keyword arguments of the model builder")
    epochs: int | None = Field(None, ge=1, le=1000,
                               description="epochs of this model (default: the task's, tasks.<task>.train.epochs, else train.epochs)")
    seed: int | None = Field(None, ge=0, description="train.seed for this model (default: train.seed): "
                                                     "the same model from other initial weights, e.g. for an ensemble")


class ModelEnsemble(Section):
    """One entry of ``train.ensembles``: trained classifiers of a task whose probabilities are averaged."""

    task: str = Field(description="the task whose models it combines")
    members: tuple[str, ...] = Field(min_length=2, description="the task's own model (its task name) and variants of it")


class TrainParams(Section):
    """``train``: how every model trains (a task's own model, its channels and epochs:
    ``tasks.<task>.train``, :class:`stages.tasks.settings.TrainSettings`)."""

    channels: tuple[Channel, ...] = Field(SOBEL_INPUT, description="input channels of a task's model unless it sets its own")
    variants: dict[str, ModelVariant] = Field({}, description="name -> another model of a task (models/<task>/variants/<name>/)")
    epochs: int = Field(12, ge=1, le=1000, description="epochs of a task's models unless it sets its own")
    batch_size: int = Field(64, ge=1, le=4096)
    learning_rate: float = Field(2e-3, gt=0.0, le=1.0)
    weight_decay: float = Field(1e-4, ge=0.0, le=1.0)
    patience: int = Field(5, ge=1, le=1000, description="epochs without a better validation loss before stopping")
    validation_share: float = Field(0.05, gt=0.0, lt=1.0, description="share of episodes held out (SPEC A7: 5 %)")
    split_seed: int = Field(0, ge=0)
    seed: int = Field(0, ge=0, description="seed of initialisation, shuffling and augmentation")
    device: Literal["auto", "cpu", "cuda"] = "auto"
    threads: int = Field(0, ge=0, le=256, description="torch CPU threads (0: one per core)")
    class_weighting: Literal["none", "sqrt_balanced"] = "sqrt_balanced"
    flip_augment: bool = True
    precision: Literal["auto", "fp32", "bf16"] = Field(
        "auto", description="training forward pass: auto = bf16 autocast where the device has native bf16, else fp32")
    compile: bool | Literal["auto"] = Field(
        "auto", description="torch.compile the training steps: auto = models registered as faster compiled, on a CPU "
                            "with a C++ compiler (the first epoch pays 10 to 30 s to compile, once per input shape)")
    bn_recalibration_images: int = Field(
        512, ge=1, le=1_000_000, description="training images whose batch-norm statistics are recomputed before each "
                                             "validation (stages/models/trainer.py: recalibrate_batch_norm)")
    channels_last: bool | Literal["auto"] = Field(
        "auto", description="train in NHWC memory layout, the same arithmetic: auto = the models registered as faster "
                            "so, in fp32 on a CPU")
    aux_weight: float = Field(1.0, ge=0.0, le=100.0, description="weight of the auxiliary regression loss (tasks.<task>.train.aux_features) beside the cross-entropy")
    ensembles: dict[str, ModelEnsemble] = Field(
        {}, description="name -> trained classifiers of a task averaged into one (stages/learning/ensemble.py: models/<task>/ensembles/<name>/)")

    @model_validator(mode="after")
    def _ensemble_members(self) -> "TrainParams":
        for name, ensemble in self.ensembles.items():
            if name in self.variants:
                raise ValueError(f"ensembles.{name}: the name is a variant's too; give the ensemble another")
            for member in ensemble.members:
                variant = self.variants.get(member)
                if member != ensemble.task and (variant is None or variant.task != ensemble.task):
                    raise ValueError(f"ensembles.{name}.members: {member!r} is neither {ensemble.task!r} (the task's own "
                                     f"model) nor a variant of it in train.variants")
            if len(set(ensemble.members)) != len(ensemble.members):
                raise ValueError(f"ensembles.{name}.members: {list(ensemble.members)} names a model twice")
        return self


class EvaluateParams(Section):
    """``evaluate``: how presence is judged and how inference is timed."""

    presence_min_pixels: int = Field(20, ge=1, le=100_000, description="pixels a predicted mode needs to count as present")
    timing_runs: int = Field(50, ge=5, le=10_000, description="timed single-image inferences (median reported)")
    robust_seed: int = Field(1, ge=0, le=2**31 - 1, description="render.seed of the second synthetic test set")
    shifts: dict[str, Shift] = Field(
        DEFAULT_SHIFTS, description="the robustness suite: name -> one shift family and its magnitude "
                                    "(stages/depth/shifts.py), each switchable with enabled")

    @model_validator(mode="after")
    def _shift_names(self) -> "EvaluateParams":
        for name in self.shifts:
            if name == CLEAN or not name.replace("_", "").isalnum() or name != name.lower():
                raise ValueError(f"shifts.{name}: expected a lower-case name of letters, digits and '_', other than "
                                 f"{CLEAN!r} (the suite's unshifted reference)")
        return self

    def enabled_shifts(self) -> dict[str, Shift]:
        """The switched-on families of the suite, in their order in params.yaml."""
        return {name: shift for name, shift in self.shifts.items() if shift.enabled}
