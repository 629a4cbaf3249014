"""The shortcut report's pieces (pipeline.core.evaluation.shortcuts)."""

from __future__ import annotations

import numpy as np

from pipeline.core.base.schema import CLASS_IDS
from pipeline.core.evaluation.shortcuts import auc, infra_vs_ground_auc, markdown, memoriser

G, I = CLASS_IDS["ground"], CLASS_IDS["infrastructure"]


def test_auc_of_a_perfect_a_reversed_and_a_useless_score():
    assert auc(np.array([2.0, 3.0]), np.array([0.0, 1.0])) == 1.0
    assert auc(np.array([0.0, 1.0]), np.array([2.0, 3.0])) == 0.0
    assert auc(np.array([1.0, 1.0]), np.array([1.0, 1.0])) == 0.5
    assert auc(np.array([]), np.array([1.0])) is None
    labels = np.array([G, G, I, I])
    a = infra_vs_ground_auc({"z": np.array([3.0, 4.0, 1.0, 2.0])}, labels)["z"]
    assert a == {"auc": 0.0, "separation": 1.0}


def test_memoriser_recalls_a_shared_layout_and_not_a_new_one():
    rng = np.random.default_rng(0)
    walls = rng.uniform(-50, 50, (200, 3))
    ground = rng.uniform(-50, 50, (800, 3))
    train = np.concatenate([walls, ground])
    lab = np.array([I] * 200 + [G] * 800)
    # same layout seen again (a little noise): the memoriser labels it as well as the truth
    same = memoriser(train, lab, train + rng.normal(0, 0.05, train.shape), lab)
    assert same["accuracy"] > 0.95 and same["class_prior"] == 0.8
    # another layout: no better than the prior
    other = rng.uniform(-50, 50, (1000, 3))
    new = memoriser(train, lab, other, rng.choice([I, G], 1000, p=[0.2, 0.8]))
    assert new["accuracy"] <= new["class_prior"] + 0.03
    rep = {
        "campaign": "c",
        "returns": 1000,
        "returns_with_pose": 1000,
        "auc_infrastructure_vs_ground": {"z": {"auc": 0.5, "separation": 0.5}},
        "memoriser": {"seed1": same},
        "distributions": {},
    }
    assert "| seed1 | 1000 |" in markdown(rep)
