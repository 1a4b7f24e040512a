"""DeepLabV3+ crack segmentation models (segmentation-models-pytorch), their configurations,
weights files and inference.

Two configurations matter (paper Sec. III-A): ``PAPER_VISION`` — ResNet-101, output stride 8,
full-resolution input, cross-entropy with crack pixels weighted 10× — and ``CPU_VISION``, which
trains on two CPU cores in under an hour: ResNet-18 at output stride 16 with a 128-channel decoder,
the same loss. The paper starts from COCO-pretrained weights; we never download weights
(``encoder_weights=None``), so every model here is trained from scratch on our own synthetic data.

Weights files are safetensors (fp16 storage) whose metadata carries the model configuration, so a
file alone rebuilds its model.
"""

import hashlib
import json
import threading
import warnings
from collections import OrderedDict
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import torch
# Imported here, not where first used: it pulls in triton, whose native library crashes the
# process when it loads after Drake's VTK renderer has rendered (seen with drake 1.51 + torch
# 2.14.1). Importing this module before rendering keeps the order safe.
import segmentation_models_pytorch as smp

from drake_crack.vision.errors import WeightsError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
# The encoder needs a multiple of its output stride (16 or 8); padding by reflection to 32 gives
# the border rows real-looking context, which scored better than the stride alone: the fast
# tactile model's held-out IoU 0.922 against 0.918 at 320×240 (issue 22).
INPUT_MULTIPLE_PX = 32


@dataclass
class SegmentationModelConfig:
    """A two-class (background, crack) DeepLabV3+."""

    encoder: str = "resnet18"
    output_stride: int = 16
    decoder_channels: int = 128
    crack_class_weight: float = 10.0
    input_scale: float = 1.0       # images are resized by this before the network
    # Crack where the probability exceeds this. The crack-class weight pushes probabilities up
    # (at weight w the loss's optimum is w·p / (w·p + 1 − p)), so 0.5 over-paints; training
    # ends by choosing it on the validation set (``vision.train.calibrate_threshold``).
    threshold: float = 0.5
    # For our renderer's images, when training calibrated one on its generated sources apart
    # from the real photos' (``threshold``): the two domains' probabilities differ, and one
    # threshold cannot suit both. None: ``threshold`` for both.
    rendered_threshold: Optional[float] = None
    # What the network reads: "rgb", the frame itself, or "difference", the frame against the
    # sensor's no-contact reference frame (``station.gelsight_variation.difference_image``) —
    # tactile models only; the card says which, and the segmenter refuses a frame without one.
    input: str = "rgb"

    def threshold_for(self, rendered: bool) -> float:
        """The mask threshold for a rendered (simulated) camera's images or a real camera's."""
        if rendered and self.rendered_threshold is not None:
            return self.rendered_threshold
        return self.threshold


PAPER_VISION = SegmentationModelConfig(encoder="resnet101", output_stride=8,
                                       decoder_channels=256, crack_class_weight=10.0)
CPU_VISION = SegmentationModelConfig()


def build_model(config: SegmentationModelConfig) -> torch.nn.Module:
    return smp.DeepLabV3Plus(encoder_name=config.encoder, encoder_weights=None,
                             encoder_output_stride=config.output_stride,
                             decoder_channels=config.decoder_channels, classes=2)


def save_weights(model: torch.nn.Module, config: SegmentationModelConfig, path: str | Path,
                 kind: str, extra: dict | None = None) -> Path:
    """Writes the model's parameters and buffers as fp16 safetensors with the config inside."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: (v.detach().to(torch.float16) if v.is_floating_point() else v.detach()).cpu()
               .contiguous() for k, v in model.state_dict().items()}
    metadata = {"kind": kind, "config": json.dumps(asdict(config)),
                "extra": json.dumps(extra or {})}
    tmp = path.with_suffix(path.suffix + ".tmp")
    save_file(tensors, str(tmp), metadata=metadata)
    tmp.replace(path)
    return path


MODEL_INPUTS = ("rgb", "difference")


def weights_digest(path: str | Path) -> str:
    """The SHA-256 of a weights file's bytes: which model a result came from, whatever its path
    (a file replaced in place keeps its path)."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"weights file not found: {path}")
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_weights(path: str | Path, kind: str) -> tuple[torch.nn.Module, SegmentationModelConfig,
                                                        dict]:
    """Rebuilds a model from a weights file (eval mode, float32)."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"weights file not found: {path}")
    try:
        with safe_open(str(path), framework="pt") as f:
            metadata = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as e:  # safetensors raises its own error types for corrupt files
        raise WeightsError(f"{path}: not a readable safetensors weights file ({e})") from None
    if metadata.get("kind") != kind:
        raise WeightsError(f"{path}: holds '{metadata.get('kind')}' weights, expected '{kind}'")
    try:
        config = SegmentationModelConfig(**json.loads(metadata["config"]))
        if config.input not in MODEL_INPUTS:
            raise ValueError(f"input must be one of {MODEL_INPUTS}, got {config.input!r}")
        model = build_model(config)
        state = {k: v.to(model.state_dict()[k].dtype) for k, v in tensors.items()}
        model.load_state_dict(state)
    except (KeyError, TypeError, RuntimeError, ValueError) as e:
        raise WeightsError(f"{path}: weights do not fit their stored config ({e})") from None
    try:
        extra = json.loads(metadata.get("extra", "{}"))
    except json.JSONDecodeError as e:
        raise WeightsError(f"{path}: its 'extra' metadata is not JSON ({e})") from None
    if not isinstance(extra, dict):
        raise WeightsError(f"{path}: its 'extra' metadata must be a JSON object, got "
                           f"{type(extra).__name__}")
    return model.eval(), config, extra


def cpu_supports_bf16() -> bool:
    """True on CPUs with native bf16 matrix instructions (AMX or AVX-512 BF16), where bf16
    inference is about 2.5× faster than float32; elsewhere bf16 would be slower."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def resolve_precision(precision: str) -> torch.dtype | None:
    """``float32``, ``bfloat16`` or ``auto`` → the autocast dtype (None: plain float32)."""
    if precision == "float32":
        return None
    if precision == "bfloat16":
        return torch.bfloat16
    if precision == "auto":
        return torch.bfloat16 if cpu_supports_bf16() else None
    raise ValueError(f"precision: must be auto, float32 or bfloat16, got {precision!r}")


# Tracing changes the process's warning filters (``warnings.catch_warnings``), so two segmenters
# (the vision one, the tactile one's worker thread) trace one at a time.
_TRACE_LOCK = threading.Lock()


class InferenceNetwork:
    """A loaded model for inference only: per input shape, traced and frozen for the CPU
    (TorchScript: batch norms folded into the convolutions, oneDNN-prepacked weights, channels
    last), which takes about half the eager time on one core (BENCHMARKS.md, issue 22); outputs
    equal the module's to float32 rounding. The module's weights must not change afterwards, so
    training validates with the module itself. Under autocast (bf16, which ``precision: auto``
    picks on AMX CPUs) the module runs eagerly: a trace would fix its dtypes. Each shape's
    frozen copy holds its own weights: the ``MAX_SHAPES`` most recent shapes are kept.

    Simplified: TorchScript is deprecated in torch 2.14 (its FutureWarnings are silenced here)
    and is the one freezing path that needs no compiler at run time."""

    MAX_SHAPES = 4

    def __init__(self, module: torch.nn.Module):
        self.module = module.eval().to(memory_format=torch.channels_last)
        self._frozen: OrderedDict[tuple[int, ...], torch.jit.ScriptModule] = OrderedDict()

    @property
    def traced_shapes(self) -> tuple[tuple[int, ...], ...]:
        """The input shapes with a frozen network, least recently used first."""
        return tuple(self._frozen)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if torch.is_autocast_enabled("cpu"):
            return self.module(x)
        shape = tuple(x.shape)
        with _TRACE_LOCK:
            if shape not in self._frozen:
                with warnings.catch_warnings():
                    warnings.filterwarnings("ignore", category=FutureWarning,
                                            message=r"`torch\.jit\.")
                    self._frozen[shape] = torch.jit.optimize_for_inference(torch.jit.freeze(
                        torch.jit.trace(self.module, x, check_trace=False)))
                while len(self._frozen) > self.MAX_SHAPES:
                    self._frozen.popitem(last=False)
            self._frozen.move_to_end(shape)
            frozen = self._frozen[shape]
        return frozen(x)


def load_network(path: str | Path, kind: str) -> tuple[InferenceNetwork,
                                                        SegmentationModelConfig, dict]:
    """``load_weights`` for inference: the model as an ``InferenceNetwork``."""
    model, config, extra = load_weights(path, kind)
    return InferenceNetwork(model), config, extra


def to_input(rgb: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 RGB → normalised (1, 3, H, W) float tensor."""
    x = torch.from_numpy(np.ascontiguousarray(rgb[..., :3])).float().div_(255.0)
    mean = torch.tensor(IMAGENET_MEAN).view(1, 1, 3)
    std = torch.tensor(IMAGENET_STD).view(1, 1, 3)
    return ((x - mean) / std).permute(2, 0, 1).unsqueeze(0)


def predict_probability(model: "torch.nn.Module | InferenceNetwork", rgb: np.ndarray,
                        autocast_dtype: torch.dtype | None = None,
                        input_scale: float = 1.0) -> np.ndarray:
    """Crack probability (H, W) float32 for one RGB image of any size (padded internally; run at
    ``input_scale`` of the image's resolution and brought back to it)."""
    full_h, full_w = rgb.shape[:2]
    if input_scale != 1.0:
        import cv2

        rgb = cv2.resize(np.ascontiguousarray(rgb[..., :3]), None, fx=input_scale,
                         fy=input_scale, interpolation=cv2.INTER_AREA)
    h, w = rgb.shape[:2]
    pad_h = (-h) % INPUT_MULTIPLE_PX
    pad_w = (-w) % INPUT_MULTIPLE_PX
    x = to_input(rgb)
    if pad_h or pad_w:
        x = torch.nn.functional.pad(x, (0, pad_w, 0, pad_h), mode="reflect")
    x = x.contiguous(memory_format=torch.channels_last)
    if isinstance(model, torch.nn.Module):
        model = model.to(memory_format=torch.channels_last)
    with torch.inference_mode(), torch.autocast("cpu", dtype=autocast_dtype or torch.bfloat16,
                                                enabled=autocast_dtype is not None):
        logits = model(x)[:, :, :h, :w].float()
    probability = torch.softmax(logits, dim=1)[0, 1].numpy()
    if (h, w) != (full_h, full_w):
        import cv2

        probability = cv2.resize(probability, (full_w, full_h), interpolation=cv2.INTER_LINEAR)
    return probability
