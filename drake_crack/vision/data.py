"""Training data for segmentation: image/mask folders (ours or a user's real data set), random
crops biased towards cracks, and photometric augmentation.

A folder data set is two folders with the same file stems: ``images/`` (PNG or JPG, RGB) and
``masks/`` (PNG or JPG, crack where > 0) — our generator's layout and that of public crack data
sets such as CrackForest. When ``meta/<stem>.json`` holds a ``roi_box`` (our generator writes one), only that
region (with a margin) is kept in memory: the part, not the empty table around it.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from drake_crack.vision.errors import DatasetError
from drake_crack.vision.model import to_input

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
ROI_MARGIN_PX = 48
LABEL_COVERAGE = 0.25


# The label of a pixel that is neither trained on nor scored (torch's cross-entropy default).
IGNORE_INDEX = -100


@dataclass
class Sample:
    stem: str
    rgb: np.ndarray        # (H, W, 3) uint8
    mask: np.ndarray       # (H, W) bool
    # (H, W) bool: pixels whose label the image cannot show (a tactile view past the part's
    # edge, ``tactile.dataset``), neither trained on nor scored; None: every pixel counts.
    ignore: np.ndarray | None = None

    def scored(self, pred: np.ndarray) -> np.ndarray:
        """``pred`` with the ignored pixels set to no crack, as the label has them: counts of
        the crack class then leave them out."""
        return pred if self.ignore is None else np.asarray(pred, bool) & ~self.ignore


def find_pairs(images_dir: Path, masks_dir: Path, stems: set[str] | None = None
               ) -> list[tuple[str, Path, Path]]:
    """(stem, image path, mask path) for every image with a mask of the same stem (of those in
    ``stems`` when given)."""
    if not images_dir.is_dir():
        raise DatasetError(f"images folder not found: {images_dir}")
    if not masks_dir.is_dir():
        raise DatasetError(f"masks folder not found: {masks_dir}")
    masks = {p.stem: p for p in masks_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    pairs = []
    for image in sorted(images_dir.iterdir()):
        if (image.suffix.lower() in IMAGE_SUFFIXES and image.stem in masks
                and (stems is None or image.stem in stems)):
            pairs.append((image.stem, image, masks[image.stem]))
    if not pairs:
        among = "" if stems is None else f" among the {len(stems)} stems asked for"
        raise DatasetError(f"no image in {images_dir} has a mask of the same stem in "
                           f"{masks_dir}{among}")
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


def read_reference(root: Path, stem: str) -> np.ndarray:
    """The no-contact reference frame (RGB) of image ``stem`` of a data set folder
    (``references/<stem>.png``, as ``make-dataset tactile --sensor-variation`` writes)."""
    path = Path(root) / "references" / f"{stem}.png"
    frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if frame is None:
        raise DatasetError(f"{path}: no reference frame (a model reading difference images needs "
                           "one per image: make-dataset tactile --sensor-variation writes them)")
    return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)


def read_off_part(root: Path, stem: str) -> np.ndarray | None:
    """The pixels of image ``stem`` past the part's edge (``parts/<stem>.png`` of a tactile data
    set, the part where > 0), or None when the folder has no ``parts/``."""
    if not (Path(root) / "parts").is_dir():
        return None
    path = Path(root) / "parts" / f"{stem}.png"
    part = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if part is None:
        raise DatasetError(f"{path}: missing (parts/ holds one per image; the data set's "
                           "make-dataset command run again adds it)")
    return part == 0


def load_folder(images_dir: str | Path, masks_dir: str | Path,
                meta_dir: str | Path | None = None, stems: set[str] | None = None
                ) -> list[Sample]:
    images_dir, masks_dir = Path(images_dir), Path(masks_dir)
    meta = Path(meta_dir) if meta_dir is not None else None
    return [load_sample(stem, i, m, meta)
            for stem, i, m in find_pairs(images_dir, masks_dir, stems)]


def rescale(sample: Sample, scale: float) -> Sample:
    """The sample at ``scale`` of its resolution (area-averaged image, nearest-neighbour masks)."""
    rgb = cv2.resize(sample.rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)

    def nearest(mask: np.ndarray) -> np.ndarray:
        return cv2.resize(mask.astype(np.uint8), (rgb.shape[1], rgb.shape[0]),
                          interpolation=cv2.INTER_NEAREST).astype(bool)

    return Sample(sample.stem, rgb, nearest(sample.mask),
                  None if sample.ignore is None else nearest(sample.ignore))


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
    """Crops and their augmentation. The first group always applies; the real-camera group is off
    at 0 (the synthetic-only configs predate it and must reproduce their batches)."""

    size_px: int = 320
    crack_centred_probability: float = 0.7
    brightness: float = 0.25      # ± relative gain
    contrast: float = 0.25
    gamma: float = 0.25
    noise_sigma: float = 4.0      # 8-bit levels, upper bound
    blur_sigma_px: float = 0.8    # upper bound
    # What a real camera over a real surface adds.
    scale: float = 0.0            # ± relative zoom (0.3: the crop covers 0.77–1.43 × its size)
    rotation_deg: float = 0.0     # ± any-angle rotation, on top of quarter turns and flips
    white_balance: float = 0.0    # ± per-channel gain
    saturation: float = 0.0       # ± colour saturation
    defocus_probability: float = 0.0
    defocus_radius_px: float = 2.0     # upper bound of the disc blur's radius
    motion_blur_probability: float = 0.0
    motion_blur_px: float = 7.0        # upper bound of the streak length
    jpeg_probability: float = 0.0
    jpeg_quality: list[int] = field(default_factory=lambda: [35, 95])   # min, max


def crop_config_problem(c: CropConfig) -> str:
    """``crop.field: what is wrong`` for the first setting out of range, "" when all are fine."""
    if c.size_px < 16:
        return f"crop.size_px: must be >= 16, got {c.size_px}"
    for name in ("crack_centred_probability", "defocus_probability", "motion_blur_probability",
                 "jpeg_probability"):
        if not 0.0 <= getattr(c, name) <= 1.0:
            return f"crop.{name}: must be in [0, 1], got {getattr(c, name)}"
    for name in ("brightness", "contrast", "gamma", "noise_sigma", "blur_sigma_px",
                 "rotation_deg", "white_balance", "saturation", "defocus_radius_px",
                 "motion_blur_px"):
        if not getattr(c, name) >= 0.0:
            return f"crop.{name}: must be >= 0, got {getattr(c, name)}"
    if not 0.0 <= c.scale < 1.0:
        return f"crop.scale: must be in [0, 1), got {c.scale}"
    if len(c.jpeg_quality) != 2 or not 1 <= c.jpeg_quality[0] <= c.jpeg_quality[1] <= 100:
        return f"crop.jpeg_quality: must be 1 <= low <= high <= 100, got {list(c.jpeg_quality)}"
    return ""


@dataclass
class Batch:
    images: torch.Tensor     # (B, 3, S, S), normalised
    labels: torch.Tensor     # (B, S, S) int64, 1 = crack, IGNORE_INDEX = neither
    sources: np.ndarray      # (B,) index of the source each crop came from
    stems: list[str]         # the image each crop came from


class CropSampler:
    """Augmented crops from one or more sources of samples: each crop's source is drawn with
    probability proportional to its weight, then an image of it uniformly. Batch ``step`` comes
    from its own generator seeded by (seed, step), so training resumed at a step sees exactly the
    batches it would have seen; with one source no draw is spent on choosing it."""

    def __init__(self, sources: list[list[Sample]], weights: list[float], crop: CropConfig,
                 seed: int):
        if len(sources) != len(weights) or not sources or not all(sources):
            raise DatasetError("every training source needs at least one image and a weight")
        total = float(sum(weights))
        if not total > 0.0 or min(weights) < 0.0:
            raise DatasetError(f"source weights must be >= 0 with a positive sum, got {weights}")
        self._sources = sources
        self._p = np.asarray(weights, float) / total
        self._crop = crop
        self._seed = seed
        self._crack_pixels = [[np.argwhere(s.mask) for s in source] for source in sources]

    def batch(self, step: int, batch_size: int) -> Batch:
        rng = np.random.default_rng([self._seed, step])
        crops = []
        for _ in range(batch_size):
            source = int(rng.choice(len(self._p), p=self._p)) if len(self._p) > 1 else 0
            crops.append((source, *self.sample(rng, source)))
        images = torch.cat([to_input(img) for _, img, _, _, _ in crops])
        labels = np.stack([lab for _, _, lab, _, _ in crops]).astype(np.int64)
        for k, (_, _, _, ignore, _) in enumerate(crops):
            if ignore is not None:
                labels[k][ignore] = IGNORE_INDEX
        return Batch(images, torch.from_numpy(labels), np.array([c[0] for c in crops]),
                     [c[4] for c in crops])

    def sample(self, rng: np.random.Generator, source: int = 0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, str]:
        """One augmented crop of ``source``: (S, S, 3) uint8 image, (S, S) bool label, (S, S)
        bool ignored pixels (None: none), stem. The ignored pixels draw nothing from ``rng``:
        a sample without them crops as it always did."""
        c = self._crop
        k = int(rng.integers(len(self._sources[source])))
        s = self._sources[source][k]
        cracks = self._crack_pixels[source][k]
        if c.scale > 0.0 or c.rotation_deg > 0.0:
            img, lab, ign = self._warped_crop(s, cracks, rng)
        else:
            img, lab, ign = self._plain_crop(s, cracks, rng)
        turns = int(rng.integers(4))
        img, lab = np.rot90(img, turns), np.rot90(lab, turns)
        ign = None if ign is None else np.rot90(ign, turns)
        if rng.random() < 0.5:
            img, lab = img[:, ::-1], lab[:, ::-1]
            ign = None if ign is None else ign[:, ::-1]
        img = img / 255.0
        img = np.clip((img - img.mean()) * (1 + rng.uniform(-c.contrast, c.contrast))
                      + img.mean(), 0, 1)
        img = img ** np.exp(rng.uniform(-c.gamma, c.gamma))
        img = img * (1 + rng.uniform(-c.brightness, c.brightness))
        if c.white_balance > 0.0:
            img = img * (1 + rng.uniform(-c.white_balance, c.white_balance, 3))
        if c.saturation > 0.0:
            grey = img.mean(axis=2, keepdims=True)
            img = grey + (img - grey) * (1 + rng.uniform(-c.saturation, c.saturation))
        img = np.clip(img, 0.0, None) * 255.0
        sigma = rng.uniform(0, c.blur_sigma_px)
        if sigma > 0.3:
            img = cv2.GaussianBlur(np.ascontiguousarray(img), (0, 0), sigma)
        if c.defocus_probability > 0.0 and rng.random() < c.defocus_probability:
            img = cv2.filter2D(np.ascontiguousarray(img), -1,
                               _disc(rng.uniform(1.0, max(c.defocus_radius_px, 1.0))))
        if c.motion_blur_probability > 0.0 and rng.random() < c.motion_blur_probability:
            img = cv2.filter2D(np.ascontiguousarray(img), -1,
                               _streak(rng.uniform(2.0, max(c.motion_blur_px, 2.0)),
                                       rng.uniform(0.0, 180.0)))
        img = img + rng.normal(0, rng.uniform(0, c.noise_sigma), img.shape)
        img = np.clip(img, 0, 255).astype(np.uint8)
        if c.jpeg_probability > 0.0 and rng.random() < c.jpeg_probability:
            quality = int(rng.integers(c.jpeg_quality[0], c.jpeg_quality[1] + 1))
            _, data = cv2.imencode(".jpg", np.ascontiguousarray(img),
                                   [cv2.IMWRITE_JPEG_QUALITY, quality])
            img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        return (img, np.ascontiguousarray(lab),
                None if ign is None else np.ascontiguousarray(ign), s.stem)

    def _near_crack(self, cracks: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """With ``crack_centred_probability``, a crop centre (row, col) near a random crack
        pixel; otherwise None (the caller places the crop anywhere)."""
        size = self._crop.size_px
        if len(cracks) and rng.random() < self._crop.crack_centred_probability:
            return cracks[int(rng.integers(len(cracks)))] + rng.integers(-size // 3, size // 3, 2)
        return None

    def _plain_crop(self, s: Sample, cracks: np.ndarray, rng: np.random.Generator):
        size = self._crop.size_px
        rgb, mask, ign = s.rgb, s.mask, s.ignore
        pad_h, pad_w = max(size - rgb.shape[0], 0), max(size - rgb.shape[1], 0)
        if pad_h or pad_w:
            rgb = cv2.copyMakeBorder(rgb, 0, pad_h, 0, pad_w, cv2.BORDER_REFLECT)
            mask, ign = (None if m is None else cv2.copyMakeBorder(
                m.astype(np.uint8), 0, pad_h, 0, pad_w, cv2.BORDER_CONSTANT, value=0).astype(bool)
                for m in (mask, ign))
        h, w = mask.shape
        centre = self._near_crack(cracks, rng)
        if centre is not None:
            r0 = int(np.clip(centre[0] - size // 2, 0, h - size))
            c0 = int(np.clip(centre[1] - size // 2, 0, w - size))
        else:
            r0, c0 = int(rng.integers(0, h - size + 1)), int(rng.integers(0, w - size + 1))
        return (rgb[r0:r0 + size, c0:c0 + size].astype(np.float32),
                mask[r0:r0 + size, c0:c0 + size],
                None if ign is None else ign[r0:r0 + size, c0:c0 + size])

    def _warped_crop(self, s: Sample, cracks: np.ndarray, rng: np.random.Generator):
        """A crop zoomed by 1 ± ``scale`` and turned by ± ``rotation_deg`` about its centre;
        beyond the image the picture and its label are mirrored alike."""
        c = self._crop
        size = c.size_px
        zoom = rng.uniform(1.0 - c.scale, 1.0 + c.scale)
        angle = rng.uniform(-c.rotation_deg, c.rotation_deg)
        centre = self._near_crack(cracks, rng)
        if centre is None:
            centre = (rng.integers(0, s.mask.shape[0]), rng.integers(0, s.mask.shape[1]))
        row, col = int(centre[0]), int(centre[1])
        M = cv2.getRotationMatrix2D((float(col), float(row)), angle, zoom)
        M[:, 2] += (size / 2.0 - col, size / 2.0 - row)
        img = cv2.warpAffine(s.rgb, M, (size, size), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REFLECT_101)
        # The label warped as a coverage map and kept where it covers a quarter: at a zoom of
        # 2/3 or more an output pixel lies within 0.75 px of every labelled one, so a 1-px crack
        # stays unbroken (at a half it would break into dashes when zoomed out).
        lab = cv2.warpAffine(s.mask.astype(np.float32), M, (size, size), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REFLECT_101) >= LABEL_COVERAGE
        ign = None if s.ignore is None else cv2.warpAffine(
            s.ignore.astype(np.uint8), M, (size, size), flags=cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_REFLECT_101).astype(bool)
        return img.astype(np.float32), lab, ign


def _disc(radius_px: float) -> np.ndarray:
    """A normalised disc kernel (a defocused lens)."""
    r = int(np.ceil(radius_px))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    kernel = (x * x + y * y <= radius_px * radius_px).astype(np.float32)
    return kernel / kernel.sum()


def _streak(length_px: float, angle_deg: float) -> np.ndarray:
    """A normalised straight-line kernel (the camera or the arm moving during the exposure)."""
    n = int(np.ceil(length_px)) | 1
    kernel = np.zeros((n, n), np.float32)
    kernel[n // 2, :] = 1.0
    M = cv2.getRotationMatrix2D((n / 2 - 0.5, n / 2 - 0.5), angle_deg, 1.0)
    kernel = cv2.warpAffine(kernel, M, (n, n))
    return kernel / kernel.sum()
