"""GelSight image synthesis from the gel's height map (no calibration tables needed).

The approach of Gomes et al. (docs/facts.md): the elastomer spreads indentation, so
the contact height map is blurred within the gel; surface normals come from its gradients; the
coated gel is shaded with the Phong model under three coloured LEDs set around the pad (red,
green, blue at 120°, low elevation, each falling off across the pad like a side-lit LED), over the
image of the undeformed gel, plus sensor noise. Geometry alone decides the image: a painted fake
under the pad is flat and gives a flat image; a real gap shows its edges.

Perspective: ``gelsight.height_map`` is indexed by gel-plane point (the paper's flat-gel model).
The webcam sees the pressed gel nearer, at Z_c − h, so the picture is magnified about the optical
centre by Z_c / (Z_c − h). The magnification uses the median indentation of the contact (h varies
by a fraction of a millimetre against Z_c = 20 mm); the reconstruction, which maps pixels back
through Z_c, therefore carries the flat-gel model's real few-per-cent scale error.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from drake_crack.station.gelsight import GELSIGHT, GelSightGeometry, webcam_K


@dataclass(frozen=True)
class TactileRenderParams:
    elastomer_blur_px: float = 5.0             # ≈ 0.1 mm: the gel rounds the gap's edges
    light_elevation_deg: float = 25.0
    light_colors: tuple = ((1.0, 0.25, 0.2), (0.2, 1.0, 0.3), (0.25, 0.35, 1.0))
    light_azimuths_deg: tuple = (90.0, 210.0, 330.0)
    falloff: float = 0.35                      # LED brightness drop across the pad
    ambient: float = 0.35
    diffuse: float = 0.65
    specular: float = 0.25
    shininess: float = 12.0
    albedo: tuple = (0.75, 0.72, 0.70)
    texture_m: float = 3e-6                    # the contact surface's own roughness
    noise_sigma: float = 2.0                   # 8-bit levels


def _power(x: np.ndarray, n: float) -> np.ndarray:
    """x ** n by squaring for a small whole n (a Phong exponent): a few products, not a pow."""
    if n != int(n) or not 0 < n <= 64:
        return x ** np.float32(n)
    n, result, base = int(n), None, x
    while n:
        if n & 1:
            result = base if result is None else result * base
        n >>= 1
        if n:
            base = base * base
    return result


class TactileRenderer:
    """Renders 8-bit RGB tactile images (rows × cols of the webcam) from height maps.

    For speed the shading runs at ``shading_scale`` of the image resolution (the blurred gel is
    smooth at that scale) and one remap brings it to full resolution together with the webcam's
    magnification; sensor noise and the surface grain come from banks drawn once, cut at random
    offsets per frame."""

    NOISE_BANK = 4
    NOISE_MARGIN_PX = 64

    def __init__(self, params: TactileRenderParams = TactileRenderParams(),
                 geometry: GelSightGeometry = GELSIGHT, shading_scale: float = 0.5,
                 seed: int = 0):
        self.params = params
        self.geometry = geometry
        self._scale = shading_scale
        h, w = geometry.image_height_px, geometry.image_width_px
        self._shape = (h, w)
        self._small = (int(round(h * shading_scale)), int(round(w * shading_scale)))
        self._pixel_m = geometry.view_width_m / w / shading_scale
        K = webcam_K(geometry)
        self._cu, self._cv = np.float32(K[0, 2]), np.float32(K[1, 2])
        elevation = np.deg2rad(params.light_elevation_deg)
        azimuths = np.deg2rad(np.asarray(params.light_azimuths_deg, np.float32))
        # Light directions (towards the lights) and Blinn half vectors with the webcam (at −z,
        # looking up at the gel), one column per LED.
        self._L = np.stack([np.cos(elevation) * np.cos(azimuths),
                            np.cos(elevation) * np.sin(azimuths),
                            np.full_like(azimuths, np.sin(elevation))]).astype(np.float32)
        half = self._L + np.array([[0.0], [0.0], [1.0]], np.float32)
        self._H = (half / np.linalg.norm(half, axis=0, keepdims=True)).astype(np.float32)
        colors = np.asarray(params.light_colors, np.float32)                 # (lights, RGB)
        albedo = np.asarray(params.albedo, np.float32)
        self._diffuse_rgb = params.diffuse * colors * albedo                 # (lights, RGB)
        self._specular_rgb = params.specular * colors
        self._ambient_rgb = params.ambient * albedo
        # Each LED is brighter on the side of the pad it sits on.
        sv, su = np.mgrid[0:self._small[0], 0:self._small[1]].astype(np.float32) / shading_scale
        side = (((su - self._cu)[..., None] * np.cos(azimuths) +
                 (sv - self._cv)[..., None] * np.sin(azimuths)) / (w / 2))
        self._gain = (1.0 + params.falloff * side).astype(np.float32).reshape(-1, len(azimuths))
        bank = np.random.default_rng([seed, 0x6E1])
        m = self.NOISE_MARGIN_PX
        self._noise = bank.standard_normal((self.NOISE_BANK, h + m, w + m, 3), dtype=np.float32)
        grain = bank.standard_normal((h + m, w + m), dtype=np.float32)
        grain = cv2.GaussianBlur(grain, (0, 0), 1.5)
        self._grain = grain / grain.std()

    def shade(self, height_m: np.ndarray) -> np.ndarray:
        """Phong (Blinn) shading of the gel surface indented by ``height_m`` (float32 RGB 0..1)
        at the shading resolution."""
        p = self.params
        scale = np.float32(1.0 / (8 * self._pixel_m))
        gx = cv2.Sobel(height_m, cv2.CV_32F, 1, 0, ksize=3) * scale
        gy = cv2.Sobel(height_m, cv2.CV_32F, 0, 1, ksize=3) * scale
        # The gel is pushed towards the webcam (+h towards it): the normal tilts against the
        # gradient.
        inv = 1.0 / np.sqrt(gx * gx + gy * gy + np.float32(1.0))
        normals = np.stack([-gx * inv, -gy * inv, inv], axis=-1).reshape(-1, 3)
        lambert = np.maximum(normals @ self._L, 0) * self._gain
        specular = _power(np.maximum(normals @ self._H, 0), p.shininess) * self._gain
        image = lambert @ self._diffuse_rgb + specular @ self._specular_rgb + self._ambient_rgb
        return image.reshape(*height_m.shape, 3)

    def colour_per_gradient(self, slope: float = 0.05) -> np.ndarray:
        """(3, 2): the 8-bit RGB change at the pad's centre per unit slope of the gel's height
        towards increasing image column and row — the linearised colour-to-gradient model a
        GelSight's photometric calibration (a pressed ball) measures, here read off the shading
        of gel planes tilted by ``slope``."""
        h, w = self._small
        rows, cols = np.mgrid[0:h, 0:w].astype(np.float32) * np.float32(self._pixel_m)
        flat = self.shade(np.zeros((h, w), np.float32))[h // 2, w // 2]
        return np.column_stack([
            (self.shade(np.float32(slope) * tilt)[h // 2, w // 2] - flat) / slope * 255.0
            for tilt in (cols, rows)])

    def _cut(self, bank: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        r, c = rng.integers(0, self.NOISE_MARGIN_PX, 2)
        h, w = self._shape
        return bank[r:r + h, c:c + w]

    def render(self, height_map_m: np.ndarray, rng: np.random.Generator | None = None
               ) -> np.ndarray:
        """The webcam's (H, W, 3) uint8 RGB image of the gel pressed as ``height_map_m``."""
        p = self.params
        h = np.asarray(height_map_m, np.float32)
        contact = h > 0
        if p.texture_m > 0 and rng is not None and contact.any():
            h = h + np.where(contact, self._cut(self._grain, rng) * np.float32(p.texture_m), 0)
        small = cv2.resize(h, (self._small[1], self._small[0]), interpolation=cv2.INTER_AREA)
        if p.elastomer_blur_px > 0:
            # The blur at the shading resolution: the same spread, a quarter of the pixels.
            small = cv2.GaussianBlur(small, (0, 0), p.elastomer_blur_px * self._scale)
        image = self.shade(small) * np.float32(255.0)
        # One warp: shading resolution → image resolution, magnified about the optical centre
        # as the webcam sees the pressed gel.
        magnify = 1.0 / self.magnification(height_map_m)
        # Output pixel (u, v) reads the shading image at ((c + (u − c)·m + ½)·s − ½).
        scale = self._scale * magnify
        shift_u = (self._cu * (1.0 - magnify) + 0.5) * self._scale - 0.5
        shift_v = (self._cv * (1.0 - magnify) + 0.5) * self._scale - 0.5
        image = cv2.warpAffine(image, np.array([[scale, 0.0, shift_u], [0.0, scale, shift_v]]),
                               (self._shape[1], self._shape[0]),
                               flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_REPLICATE)
        if p.noise_sigma > 0 and rng is not None:
            image += np.float32(p.noise_sigma) * self._cut(
                self._noise[int(rng.integers(self.NOISE_BANK))], rng)
        return np.clip(image, 0, 255).astype(np.uint8)

    def render_untouched(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """The webcam's frame with the pad in the air: a sensor's no-contact reference."""
        g = self.geometry
        return self.render(np.zeros((g.image_height_px, g.image_width_px), np.float32), rng)

    def magnification(self, height_map_m: np.ndarray) -> float:
        """Z_c / (Z_c − h) of a capture: how much larger than the gel-plane model the webcam sees
        the pressed surface."""
        # The median indentation of every fourth pixel each way: the same to a micrometre.
        sampled = np.asarray(height_map_m)[::4, ::4]
        pressed = sampled[sampled > 0]
        if not len(pressed):
            pressed = height_map_m[height_map_m > 0]
        if not len(pressed):
            return 1.0
        return self.geometry.Z_c_m / (self.geometry.Z_c_m - float(np.median(pressed)))


class GelSightImage(LeafSystem):
    """The simulated GelSight webcam. Input ``height_map`` (numpy, metres, gel-plane pixels);
    output ``image`` (numpy (H, W, 3) uint8 RGB). Noise is seeded by (seed, time), so the same
    capture reads the same twice. Rendering runs only when the output is evaluated (a capture).
    Output ``reference_image``: the no-contact frame (the pad in the air, its own noise draw),
    rendered once, as a real sensor's reference is captured once before the arm moves."""

    def __init__(self, renderer: TactileRenderer, seed: int):
        super().__init__()
        self._renderer = renderer
        self._seed = seed
        g = renderer.geometry
        self._height = self.DeclareAbstractInputPort(
            "height_map", AbstractValue.Make(np.zeros((g.image_height_px, g.image_width_px),
                                                      np.float32)))
        blank = np.zeros((g.image_height_px, g.image_width_px, 3), np.uint8)
        self.DeclareAbstractOutputPort("image", lambda: AbstractValue.Make(blank),
                                       self._calc_image)
        reference = renderer.render_untouched(np.random.default_rng([seed, 7]))
        reference.setflags(write=False)
        self.DeclareAbstractOutputPort(
            "reference_image", lambda: AbstractValue.Make(blank),
            lambda context, output: output.set_value(reference),
            prerequisites_of_calc={self.nothing_ticket()})

    def _calc_image(self, context, output) -> None:
        rng = np.random.default_rng([self._seed, 6, int(round(context.get_time() * 1e6))])
        output.set_value(self._renderer.render(self._height.Eval(context), rng))
