"""``report.html`` of an inspection run: pictures people would rather look at than read, and the
metrics tables. Self-contained: pictures are inlined as JPEG (the page stays small), each also
written full size as PNG under ``report_files/`` beside it. Camera pictures are cropped to the
part; the cracks have a table, a map with their ids over the top view and a width profile each
(measured against the ground truth); the run's settings are a table of dotted keys."""

from __future__ import annotations

import base64
import html
from pathlib import Path

import cv2
import numpy as np

from drake_crack.evaluation.metrics import to_structure_frame
from drake_crack.vision.labels import CameraLabels

METHOD_COLORS_BGR = {"vision": (80, 80, 255), "aligned_vision": (0, 0, 220),
                     "passive_tactile": (0, 200, 255), "active_tactile": (0, 180, 0)}


# Inlined pictures: JPEG at this quality keeps a run's page to a few hundred kilobytes.
JPEG_QUALITY = 85
# Room round the part when camera pictures are cropped to it (px).
CROP_MARGIN_PX = 40
VERDICT_COLORS_BGR = {"real": (0, 170, 0), "fake": (0, 0, 230), "unconfirmed": (130, 130, 130)}


def _jpeg_data_uri(image_bgr: np.ndarray) -> str:
    ok, buffer = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return "data:image/jpeg;base64," + base64.b64encode(buffer.tobytes()).decode()


def part_box(part_mask: np.ndarray, margin_px: int = CROP_MARGIN_PX
             ) -> tuple[int, int, int, int] | None:
    """(row0, row1, col0, col1) round the part's pixels, with a margin; None without any."""
    rows, cols = np.nonzero(part_mask)
    if len(rows) == 0:
        return None
    h, w = part_mask.shape
    return (max(int(rows.min()) - margin_px, 0), min(int(rows.max()) + margin_px + 1, h),
            max(int(cols.min()) - margin_px, 0), min(int(cols.max()) + margin_px + 1, w))


def crop_camera_pictures(pictures: dict[str, np.ndarray], shape: tuple[int, int],
                         box: tuple[int, int, int, int] | None) -> dict[str, np.ndarray]:
    """The camera-frame pictures (those of the camera image's ``shape``) cropped to ``box``."""
    if box is None:
        return dict(pictures)
    r0, r1, c0, c1 = box
    return {t: (img[r0:r1, c0:c1] if img.shape[:2] == tuple(shape) else img)
            for t, img in pictures.items()}


def ground_truth_overlay(rgb: np.ndarray, labels: CameraLabels) -> np.ndarray:
    """BGR camera image with the outlines of its ground-truth labels (``camera_labels``: a
    hairline as its centreline) drawn over it."""
    image = cv2.cvtColor(rgb[..., :3], cv2.COLOR_RGB2BGR)
    for mask, color in ((labels.real, (0, 220, 0)), (labels.fake, (0, 0, 255))):
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST,
                                       cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(image, contours, -1, color, 1)
    return image


def edges_picture(rgb: np.ndarray, plan, rejected: set[int], labels: dict[int, str]
                  ) -> np.ndarray:
    """Confirmed edges green, rejected red; the ground-truth label as text at each edge."""
    image = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2BGR)
    for edge, pixels in plan.edge_pixels.items():
        color = (0, 0, 255) if edge in rejected else (0, 200, 0)
        image[pixels[:, 0], pixels[:, 1]] = color
        r, c = pixels[len(pixels) // 2]
        cv2.putText(image, labels.get(edge, "?"), (int(c) + 6, int(r)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.45, color, 1, cv2.LINE_AA)
    return image


def _top_canvas(gt: dict, px_per_mm: float):
    """A blank top view of the structure and its structure-frame (m) → pixel map."""
    sx, sy = gt["size_m"][0] * 1e3, gt["size_m"][1] * 1e3
    image = np.full((int(sy * px_per_mm), int(sx * px_per_mm), 3), 245, np.uint8)

    def to_px(p_S):
        p_S = np.asarray(p_S, float)
        return np.stack([(p_S[:, 0] * 1e3 + sx / 2) * px_per_mm,
                         (sy / 2 - p_S[:, 1] * 1e3) * px_per_mm], axis=1)

    return image, to_px


def _draw_truth(image: np.ndarray, gt: dict, to_px) -> None:
    for region in gt["gap_regions"]:
        for ring in [region["exterior"], *region["interiors"]]:
            pts = np.round(to_px(np.asarray(ring))).astype(np.int32)
            cv2.polylines(image, [pts], True, (200, 80, 0), 1, cv2.LINE_AA)
    for fake in gt["fakes"]:
        for poly in fake["outline_m"]:
            pts = np.round(to_px(np.asarray(poly["exterior"]))).astype(np.int32)
            cv2.polylines(image, [pts], True, (150, 150, 150), 1, cv2.LINE_AA)


def top_view(gt: dict, X_WS, clouds_W: dict[str, np.ndarray], px_per_mm: float = 6.0
             ) -> np.ndarray:
    """The structure seen from above: ground-truth outlines (blue) and each method's points."""
    image, to_px = _top_canvas(gt, px_per_mm)
    h, w = image.shape[:2]

    for method, points_W in clouds_W.items():
        if points_W is None or len(points_W) == 0:
            continue
        uv = np.round(to_px(to_structure_frame(points_W, X_WS))).astype(int)
        keep = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        image[uv[keep, 1], uv[keep, 0]] = METHOD_COLORS_BGR.get(method, (0, 0, 0))
    _draw_truth(image, gt, to_px)
    y = 18
    for method, color in METHOD_COLORS_BGR.items():
        if method in clouds_W:
            cv2.putText(image, method, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, color, 1,
                        cv2.LINE_AA)
            y += 18
    cv2.putText(image, "ground truth", (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (200, 80, 0), 1,
                cv2.LINE_AA)
    return image


def crack_map(gt: dict, cracks: list[dict], px_per_mm: float = 6.0) -> np.ndarray:
    """The top view with every reported crack's centreline (``cracks.json`` records, structure
    frame) in its verdict's colour and its id beside it, over the ground-truth outlines."""
    image, to_px = _top_canvas(gt, px_per_mm)
    _draw_truth(image, gt, to_px)
    for crack in cracks:
        color = VERDICT_COLORS_BGR.get(crack["verdict"], (0, 0, 0))
        for line in crack["centreline_S_m"]:
            pts = np.round(to_px(np.asarray(line)[:, :2])).astype(np.int32)
            cv2.polylines(image, [pts], False, color, 2, cv2.LINE_AA)
        if crack["centreline_S_m"]:
            line = np.asarray(crack["centreline_S_m"][0])
            x, y = to_px(line[len(line) // 2: len(line) // 2 + 1, :2])[0]
            cv2.putText(image, f"#{crack['id']}", (int(x) + 8, int(y) - 6),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.6, color, 2, cv2.LINE_AA)
    y = 20
    for verdict, color in VERDICT_COLORS_BGR.items():
        cv2.putText(image, verdict, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, color, 1, cv2.LINE_AA)
        y += 18
    return image


def width_profile_plot(crack: dict, true_width_mm: np.ndarray, size=(640, 240)) -> np.ndarray:
    """One crack's width along its centreline: measured (green where touched, grey from
    vision) against the ground truth at the nearest true centreline point (blue)."""
    w, h = size
    left, right, top, bottom = 56, 16, 28, 36
    image = np.full((h, w, 3), 255, np.uint8)
    profile = crack["width_profile"]
    s = np.cumsum([0.0] + [max(b["s_mm"] - a["s_mm"], 0.0) if a["piece"] == b["piece"] else 0.0
                           for a, b in zip(profile[:-1], profile[1:])])
    measured = np.array([p["width_mm"] for p in profile])
    top_mm = max(float(np.nanmax(np.concatenate([measured, true_width_mm, [0.1]]))) * 1.15, 0.1)
    length = max(float(s[-1]), 1.0)

    def to_px(x, y):
        return (int(left + x / length * (w - left - right)),
                int(h - bottom - y / top_mm * (h - top - bottom)))

    cv2.rectangle(image, to_px(0, 0), to_px(length, top_mm), (180, 180, 180), 1)
    for value in np.linspace(0, top_mm, 4):
        cv2.putText(image, f"{value:.2f}", (4, to_px(0, value)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4, (90, 90, 90), 1, cv2.LINE_AA)
    cv2.putText(image, f"along the crack, 0-{length:.0f} mm", (left, h - 10),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (90, 90, 90), 1, cv2.LINE_AA)
    cv2.putText(image, f"crack #{crack['id']}: width mm (green touched, grey vision, blue truth)",
                (left, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (40, 40, 40), 1, cv2.LINE_AA)
    for k in range(len(profile) - 1):
        if profile[k]["piece"] != profile[k + 1]["piece"]:
            continue
        if len(true_width_mm) == len(profile) and np.isfinite(true_width_mm[k:k + 2]).all():
            cv2.line(image, to_px(s[k], true_width_mm[k]), to_px(s[k + 1], true_width_mm[k + 1]),
                     (200, 80, 0), 2, cv2.LINE_AA)
        color = (0, 170, 0) if profile[k]["source"] == "tactile" else (150, 150, 150)
        cv2.line(image, to_px(s[k], measured[k]), to_px(s[k + 1], measured[k + 1]), color, 2,
                 cv2.LINE_AA)
    return image


def _flatten(value, prefix: str = "") -> list[dict]:
    """Nested settings as rows of dotted keys and their values."""
    if isinstance(value, dict):
        rows = []
        for k, v in value.items():
            rows += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
        return rows
    if isinstance(value, float):
        value = f"{value:.6g}"
    return [{"setting": prefix, "value": value}]


def _crack_rows(cracks: list[dict]) -> list[dict]:
    rows = []
    for c in cracks:
        exceeds = c.get("exceeds_tolerable")
        rows.append({"id": c["id"], "verdict": c["verdict"], "length mm": c["length_mm"],
                     "max width mm": c["max_width_mm"], "mean width mm": c["mean_width_mm"],
                     "widths from": c["width_source"],
                     "width class": ("—" if exceeds is None else
                                     f"{'exceeds' if exceeds else 'within'} "
                                     f"{c['tolerable_width_mm']} mm ({c['exposure']})"),
                     "touches felt / flat": f"{len(c['evidence']['felt'])} / "
                                            f"{len(c['evidence']['flat'])}"})
    return rows


def _table(rows: list[dict], columns: list[str]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(r.get(c, '')))}</td>"
                                    for c in columns) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _slug(title: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in title.lower()).strip("_")[:60]


def write_report(path: Path, metrics: dict, pictures: dict[str, np.ndarray],
                 cracks: list[dict] | None = None) -> Path:
    """The page, with each picture also written full size to ``report_files/`` beside it."""
    files = path.parent / "report_files"
    files.mkdir(exist_ok=True)
    figures = []
    for k, (title, image) in enumerate(pictures.items()):
        name = f"{k:02d}_{_slug(title)}.png"
        cv2.imwrite(str(files / name), image)
        figures.append(f"<figure><a href='report_files/{name}'><img src='{_jpeg_data_uri(image)}'>"
                       f"</a><figcaption>{html.escape(title)}</figcaption></figure>")
    recon = [{"method": m, **v} for m, v in metrics.get("reconstruction", {}).items()]
    detection = [{"modality": m, **v} for m, v in metrics.get("detection", {}).items()]
    crack_rows = _crack_rows(cracks or [])
    crack_scores = metrics.get("cracks")
    cracks_html = ""
    if crack_rows:
        cracks_html = ("<h2>Cracks (cracks.json)</h2>"
                       + _table(crack_rows, list(crack_rows[0].keys()))
                       + (_table(_flatten(crack_scores), ["setting", "value"])
                          if crack_scores else ""))
    settings = _flatten({k: v for k, v in metrics.items()
                         if k in ("touches", "wall_s", "timing", "noise")})
    page = f"""<!DOCTYPE html><html><head><meta charset="utf-8">
<title>drake_crack inspection {html.escape(str(metrics.get('structure')))}</title>
<style>body{{font-family:sans-serif;margin:24px}} table{{border-collapse:collapse;margin:8px 0}}
td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}} figure{{display:inline-block;
margin:6px}} img{{max-width:640px}}</style></head><body>
<h1>Inspection of {html.escape(str(metrics.get('structure')))} (seed {metrics.get('seed')})</h1>
{cracks_html}
<h2>Detection (paper Table II)</h2>{_table(detection, ['modality', 'pix_acc', 'iou'])}
<h2>Edges</h2>{_table([metrics.get('edges', {})], list(metrics.get('edges', {}).keys()))}
<h2>Reconstruction (paper Table III)</h2>
{_table(recon, ['method', 'mean_mm', 'sd_mm', 'max_mm', 'coverage', 'points', 'robot_time_s'])}
<h2>Pictures</h2>{''.join(figures)}
<h2>Run</h2>{_table(settings, ['setting', 'value'])}
</body></html>"""
    path.write_text(page)
    return path
