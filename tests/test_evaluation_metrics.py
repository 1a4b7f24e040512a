import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_crack.evaluation import metrics as M

GT = {
    "gap_regions": [{"exterior": [[-0.01, -0.0005], [0.01, -0.0005], [0.01, 0.0005],
                                  [-0.01, 0.0005], [-0.01, -0.0005]], "interiors": []}],
    "real_cracks": [{"centreline_m": [[-0.01, 0.0], [0.01, 0.0]]}],
    "fakes": [{"centreline_m": [[-0.01, 0.02], [0.01, 0.02]]}],
}


def test_distance_to_outline_counts_height():
    segments = M.outline_segments(GT)
    d = M.distances_to_outline(np.array([[0.0, 0.0005, 0.0], [0.0, 0.0015, 0.0],
                                         [0.0, 0.0005, 0.0003]]), segments)
    np.testing.assert_allclose(d, [0.0, 0.001, 0.0003], atol=1e-12)


def test_coverage_needs_points_along_the_whole_centreline():
    half = np.column_stack([np.linspace(-0.01, 0.0, 200), np.zeros(200), np.zeros(200)])
    assert M.coverage(half, GT) == pytest.approx(0.5 + 0.0005 / 0.02, abs=0.01)
    assert M.coverage(np.zeros((0, 3)), GT) == 0.0
    scores = M.reconstruction_scores(half, GT, RigidTransform())
    assert scores["mean_mm"] == pytest.approx(0.5, abs=0.05)


def test_edges_are_labelled_by_the_nearest_ground_truth_mark():
    edges = {0: np.array([[-0.008, 0.0003, 0.0], [0.008, 0.0002, 0.0]]),
             1: np.array([[-0.008, 0.0199, 0.0], [0.008, 0.0201, 0.0]]),
             2: np.array([[-0.008, 0.04, 0.0], [0.008, 0.04, 0.0]])}
    labels = M.label_edges(edges, GT, RigidTransform())
    assert labels == {0: "real", 1: "fake", 2: "spurious"}
    counts = M.edge_counts(labels, rejected={1, 2})
    assert counts == {"real_total": 1, "real_kept": 1, "fake_total": 1, "fake_rejected": 1,
                      "spurious_total": 1, "spurious_rejected": 1}


def test_on_part_keeps_points_inside_the_inset_top_face():
    from pydrake.math import RigidTransform, RotationMatrix

    from drake_crack.evaluation.baselines import on_part

    X_WS = RigidTransform(RotationMatrix.MakeZRotation(0.5), [0.45, 0.0, 0.01])
    p_S = np.array([[0.0, 0.0, 0.0], [0.0735, 0.0, 0.0], [0.0745, 0.0, 0.0],
                    [0.0, -0.0495, 0.0], [0.0, -0.0485, 0.0], [0.08, 0.0, 0.0]])
    kept = on_part(X_WS.multiply(p_S.T).T, X_WS, (0.15, 0.10), edge_margin_m=0.001)
    np.testing.assert_allclose(X_WS.inverse().multiply(kept.T).T, p_S[[0, 1, 4]], atol=1e-12)
    assert on_part(np.zeros((0, 3)), X_WS, (0.15, 0.10), 0.001).shape == (0, 3)


def test_one_score_for_every_method():
    """Coverage is measured on all a method reconstructs, distances on its outline; a touching
    method's robot time runs from its first touch's start to its last one's end (touches that
    took no time left out), a vision baseline's is zero."""
    from types import SimpleNamespace

    from drake_crack.evaluation.run import MethodResult, score
    from drake_crack.motion.touch_log import TouchLog

    line = np.column_stack([np.linspace(-0.01, 0.01, 400), np.zeros(400), np.zeros(400)])
    touches = TouchLog(records=(SimpleNamespace(t_start_s=2.0, t_end_s=3.5),
                                SimpleNamespace(t_start_s=9.0, t_end_s=9.0),
                                SimpleNamespace(t_start_s=4.0, t_end_s=6.25)))
    touched = score(MethodResult("active_tactile", line, line, touches), GT, RigidTransform())
    assert touched["coverage"] == pytest.approx(1.0, abs=0.01)
    assert touched["robot_time_s"] == 4.25
    assert touched["mean_mm"] == pytest.approx(0.5, abs=0.05)
    seen = score(MethodResult("vision", line[:200], line[:200]), GT, RigidTransform())
    assert seen["coverage"] == pytest.approx(0.5 + 0.0005 / 0.02, abs=0.01)
    assert seen["robot_time_s"] == 0.0
    outline_only = score(MethodResult("active_tactile", line[:200], line, touches), GT,
                         RigidTransform())
    assert outline_only["points"] == 200 and outline_only["coverage"] == touched["coverage"]


def test_ideal_touches_count_both_ends_and_the_spacing_between():
    from drake_crack.evaluation.metrics import ideal_touches

    gt = {"real_cracks": [{"centreline_m": [[0.0, 0.0], [0.03, 0.0], [0.03, 0.0125]]}],
          "fakes": [{"centreline_m": [[0.0, 0.05], [0.01, 0.05]]}]}
    # 42.5 mm at 11.2 mm: 4 steps + 1; 10 mm: 1 step + 1.
    assert ideal_touches(gt, 0.0112) == 5 + 2
