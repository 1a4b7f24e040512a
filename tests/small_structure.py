"""A small structure for end-to-end runs: one real crack and one painted fake on a 70 × 50 mm
part (a handful of touches)."""

SMALL = {
    "name": "tiny", "size": [0.07, 0.05, 0.01], "color": [0.75, 0.73, 0.70],
    "cracks": [{"points": [[-0.022, -0.006], [-0.004, 0.002], [0.014, 0.0]], "width": 0.0015,
                "depth": 0.01}],
    "fakes": [{"points": [[-0.015, 0.016], [0.018, 0.014]], "width": 0.0018,
               "color": [0.12, 0.12, 0.12]}],
}
