"""Training data for segmentation: image/mask folders (ours or a user's real data set), random
crops biased towards cracks, and photometric augmentation.

A folder data set is two folders with the same file stems: ``images/`` (PNG or JPG, RGB) and
``masks/`` (PNG, crack where > 0) — our generator's layout and that of public crack data sets such
as CrackForest. When ``meta/<stem>.json`` holds a ``roi_box`` (our generator writes one), only that
region (with a margin) is kept in memory: the part, not the empty table around it.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from drake_crack.vision.errors import DatasetError
from drake_crack.vision.model import to_input

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
ROI_MARGIN_PX = 48


@dataclass
class Sample:
    stem: str
    rgb: np.ndarray        # (H, W, 3) uint8
    mask: np.ndarray       # (H, W) bool


def find_pairs(images_dir: Path, masks_dir: Path) -> list[tuple[str, Path, Path]]:
    """(stem, image path, mask path) for every image with a mask of the same stem."""
    if not images_dir.is_dir():
        raise DatasetError(f"images folder not found: {images_dir}")
    if not masks_dir.is_dir():
        raise DatasetError(f"masks folder not found: {masks_dir}")
    masks = {p.stem: p for p in masks_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    pairs = []
    for image in sorted(images_dir.iterdir()):
        if image.suffix.lower() in IMAGE_SUFFIXES and image.stem in masks:
            pairs.append((image.stem, image, masks[image.stem]))
    if not pairs:
        raise DatasetError(f"no image in {images_dir} has a mask of the same stem in {masks_dir}")
    return pairs


def load_sample(stem: str, image_path: Path, mask_path: Path, meta_dir: Path | None) -> Sample:
    rgb = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    mask = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
    if rgb is None:
        raise DatasetError(f"cannot read image {image_path}")
    if mask is None:
        raise DatasetError(f"cannot read mask {mask_path}")
    if mask.shape != rgb.shape[:2]:
        raise DatasetError(f"{mask_path}: mask is {mask.shape}, its image is {rgb.shape[:2]}")
    rgb = cv2.cvtColor(rgb, cv2.COLOR_BGR2RGB)
    meta = meta_dir / f"{stem}.json" if meta_dir is not None else None
    roi = json.loads(meta.read_text()).get("roi_box") if meta is not None and meta.exists() \
        else None
    if roi is not None:
        r0, r1, c0, c1 = roi
        h, w = mask.shape
        r0, c0 = max(r0 - ROI_MARGIN_PX, 0), max(c0 - ROI_MARGIN_PX, 0)
        r1, c1 = min(r1 + ROI_MARGIN_PX, h), min(c1 + ROI_MARGIN_PX, w)
        rgb, mask = rgb[r0:r1, c0:c1], mask[r0:r1, c0:c1]
    return Sample(stem, np.ascontiguousarray(rgb), mask > 0)


def load_folder(images_dir: str | Path, masks_dir: str | Path,
                meta_dir: str | Path | None = None) -> list[Sample]:
    images_dir, masks_dir = Path(images_dir), Path(masks_dir)
    meta = Path(meta_dir) if meta_dir is not None else None
    return [load_sample(stem, i, m, meta) for stem, i, m in find_pairs(images_dir, masks_dir)]


def rescale(sample: Sample, scale: float) -> Sample:
    """The sample at ``scale`` of its resolution (area-averaged image, nearest-neighbour mask)."""
    rgb = cv2.resize(sample.rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    mask = cv2.resize(sample.mask.astype(np.uint8), (rgb.shape[1], rgb.shape[0]),
                      interpolation=cv2.INTER_NEAREST).astype(bool)
    return Sample(sample.stem, rgb, mask)


def split_by_stem(samples: list[Sample], val_fraction: float, seed: int
                  ) -> tuple[list[Sample], list[Sample]]:
    """A deterministic split: each sample's side depends on its stem and the seed only, so adding
    samples never moves an existing one between train and validation."""
    train, val = [], []
    for s in samples:
        key = np.random.default_rng([seed, *map(ord, s.stem)]).random()
        (val if key < val_fraction else train).append(s)
    if not train or not val:
        raise DatasetError(f"split of {len(samples)} samples at val_fraction {val_fraction} "
                           "leaves one side empty")
    return train, val


@dataclass
class CropConfig:
    size_px: int = 320
    crack_centred_probability: float = 0.7
    brightness: float = 0.25      # ± relative gain
    contrast: float = 0.25
    gamma: float = 0.25
    noise_sigma: float = 4.0      # 8-bit levels, upper bound
    blur_sigma_px: float = 0.8    # upper bound


class CropSampler:
    """Augmented crops. Batch ``step`` is drawn from its own generator seeded by (seed, step), so
    training resumed at a step sees exactly the batches it would have seen."""

    def __init__(self, samples: list[Sample], crop: CropConfig, seed: int):
        self._samples = samples
        self._crop = crop
        self._seed = seed
        self._crack_pixels = [np.argwhere(s.mask) for s in samples]

    def batch(self, step: int, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 3, S, S) normalised images and (B, S, S) int64 labels."""
        rng = np.random.default_rng([self._seed, step])
        crops = [self.sample(rng) for _ in range(batch_size)]
        images = torch.cat([to_input(img) for img, _ in crops])
        labels = torch.from_numpy(np.stack([lab for _, lab in crops]).astype(np.int64))
        return images, labels

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        c = self._crop
        k = int(rng.integers(len(self._samples)))
        s = self._samples[k]
        rgb, mask = s.rgb, s.mask
        size = c.size_px
        pad_h, pad_w = max(size - rgb.shape[0], 0), max(size - rgb.shape[1], 0)
        if pad_h or pad_w:
            rgb = cv2.copyMakeBorder(rgb, 0, pad_h, 0, pad_w, cv2.BORDER_REFLECT)
            mask = cv2.copyMakeBorder(mask.astype(np.uint8), 0, pad_h, 0, pad_w,
                                      cv2.BORDER_CONSTANT, value=0).astype(bool)
        h, w = mask.shape
        cracks = self._crack_pixels[k]
        if len(cracks) and rng.random() < c.crack_centred_probability:
            r, col = cracks[int(rng.integers(len(cracks)))] + rng.integers(-size // 3, size // 3, 2)
            r0 = int(np.clip(r - size // 2, 0, h - size))
            c0 = int(np.clip(col - size // 2, 0, w - size))
        else:
            r0, c0 = int(rng.integers(0, h - size + 1)), int(rng.integers(0, w - size + 1))
        img = rgb[r0:r0 + size, c0:c0 + size].astype(np.float32)
        lab = mask[r0:r0 + size, c0:c0 + size]
        turns = int(rng.integers(4))
        img, lab = np.rot90(img, turns), np.rot90(lab, turns)
        if rng.random() < 0.5:
            img, lab = img[:, ::-1], lab[:, ::-1]
        img = img / 255.0
        img = np.clip((img - img.mean()) * (1 + rng.uniform(-c.contrast, c.contrast))
                      + img.mean(), 0, 1)
        img = img ** np.exp(rng.uniform(-c.gamma, c.gamma))
        img = img * (1 + rng.uniform(-c.brightness, c.brightness))
        img = img * 255.0
        sigma = rng.uniform(0, c.blur_sigma_px)
        if sigma > 0.3:
            img = cv2.GaussianBlur(np.ascontiguousarray(img), (0, 0), sigma)
        img = img + rng.normal(0, rng.uniform(0, c.noise_sigma), img.shape)
        return np.clip(img, 0, 255).astype(np.uint8), np.ascontiguousarray(lab)
