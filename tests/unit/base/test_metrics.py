import numpy as np
import pytest

from pipeline.core.base import metrics as M


def test_confusion_rows_are_truth_columns_are_predictions():
    cm = M.confusion_matrix(np.array([0, 0, 1, 2, 2, 2]), np.array([0, 1, 1, 2, 2, 0]), 3)
    assert cm.tolist() == [[1, 1, 0], [0, 1, 0], [1, 0, 2]]


def test_confusion_rejects_bad_ids_and_shapes():
    with pytest.raises(ValueError, match="outside 0..2"):
        M.confusion_matrix(np.array([0, 3]), np.array([0, 0]), 3)
    with pytest.raises(ValueError, match="values"):
        M.confusion_matrix(np.array([0, 1]), np.array([0]), 3)


def test_per_class_values_match_hand_computation_and_sklearn():
    from sklearn.metrics import f1_score, jaccard_score, precision_score, recall_score

    rng = np.random.default_rng(0)
    y = rng.integers(0, 4, 500)
    p = np.where(rng.random(500) < 0.7, y, rng.integers(0, 4, 500))
    m = M.class_metrics(M.confusion_matrix(y, p, 4))
    np.testing.assert_allclose(m.precision, precision_score(y, p, average=None))
    np.testing.assert_allclose(m.recall, recall_score(y, p, average=None))
    np.testing.assert_allclose(m.f1, f1_score(y, p, average=None))
    np.testing.assert_allclose(m.iou, jaccard_score(y, p, average=None))
    np.testing.assert_allclose(m.accuracy, m.recall)  # the paper's per-class accuracy
    assert m.overall_accuracy == pytest.approx((y == p).mean())
    assert m.macro_f1 == pytest.approx(f1_score(y, p, average="macro"))
    assert m.miou == pytest.approx(jaccard_score(y, p, average="macro"))
    assert m.total == 500


def test_absent_class_is_nan_and_left_out_of_macro_means():
    # Class 2 has no true returns and is never predicted; class 1 is present but never predicted.
    y = np.array([0, 0, 0, 1, 1])
    p = np.array([0, 0, 0, 0, 0])
    m = M.class_metrics(M.confusion_matrix(y, p, 3))
    assert np.isnan(m.recall[2]) and np.isnan(m.iou[2]) and np.isnan(m.f1[2])
    assert m.precision[1] == 0.0  # present but never predicted
    assert np.isnan(m.precision[2])  # absent and never predicted
    assert m.recall[1] == 0 and m.f1[1] == 0
    # macro over the 2 present classes; class 1 precision counts as 0
    assert m.macro_precision == pytest.approx((0.6 + 0.0) / 2)
    assert m.macro_recall == pytest.approx((1.0 + 0.0) / 2)
    assert m.miou == pytest.approx((0.6 + 0.0) / 2)


def test_headline_block_has_contract_keys():
    m = M.class_metrics(M.confusion_matrix(np.array([0, 1]), np.array([0, 1]), 2))
    h = M.headline(m, ("a", "b"))
    assert set(h) == {
        "accuracy",
        "macro_precision",
        "macro_recall",
        "macro_f1",
        "miou",
        "per_class",
    }
    assert set(h["per_class"]["a"]) == {"precision", "recall", "f1", "iou"}
    assert h["accuracy"] == 1.0


def test_normalise_rows():
    n = M.normalise_rows(np.array([[3, 1], [0, 0]]))
    assert n.tolist() == [[0.75, 0.25], [0.0, 0.0]]


def test_recall_by_bin():
    y = np.array([1, 1, 1, 1, 0, 0])
    p = np.array([1, 1, 0, 0, 0, 0])
    r = np.array([5.0, 15.0, 15.0, 25.0, 5.0, 99.0])  # 99 lies outside the bins
    rec, sup = M.recall_by_bin(y, p, r, np.array([0, 10, 20, 30]), 2)
    assert sup.tolist() == [[1, 1], [0, 2], [0, 1]]
    assert rec[0].tolist() == [1.0, 1.0]
    assert np.isnan(rec[1, 0]) and rec[1, 1] == 0.5 and rec[2, 1] == 0.0
    with pytest.raises(ValueError, match="increasing"):
        M.recall_by_bin(y, p, r, np.array([0, 0, 1]), 2)


def test_a_class_the_truth_lacks_is_not_present_never_zero():
    """an absent class (no airplane flew) reads "not present", not a failing 0."""
    import polars as pl

    from pipeline.core.evaluation.report_tables import per_class_frame, per_class_markdown_table

    cm = np.array([[5, 0, 1], [0, 4, 0], [0, 0, 0]])  # class 2 absent, predicted once
    h = M.headline(M.class_metrics(cm), ["a", "b", "c"])
    assert h["classes_not_present"] == ["c"]
    assert h["per_class"]["c"] == {
        "precision": None,
        "recall": None,
        "f1": None,
        "iou": None,
        "present": False,
    }
    assert "present" not in h["per_class"]["a"]
    df = per_class_frame(M.class_metrics(np.pad(cm, ((0, 2), (0, 2)))), "all_returns")
    md = per_class_markdown_table(df)
    assert isinstance(df, pl.DataFrame) and md.count("not present") == 3 * 5
