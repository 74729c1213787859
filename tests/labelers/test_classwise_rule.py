"""``benchmarks.perf.label_studies.classwise_friction_rule``: the per-contact-class μ* threshold the agreement
report fits on some scenes and scores on the others (issue 11's diagnostic of how far an analytic label that
knows where the pads meet the object could get). Synthetic trials with known rules."""

import numpy as np

from graspfactory.benchmarks.perf.label_studies import by_pad_contact, classwise_friction_rule


def _trials(n_scenes: int = 10, per: int = 20, seed: int = 0):
    rng = np.random.default_rng(seed)
    n = n_scenes * per
    pair = np.where(rng.random(n) < 0.5, "tip+tip", "interior+interior").astype(object)
    mu = rng.uniform(0.0, 3.0, n)
    mu[::7] = np.inf  # no antipodal pair on the hulls
    # tip+tip holds only below mu* 0.6; interior+interior holds whatever mu* (the pad face aligns the object)
    held = np.where(pair == "tip+tip", mu <= 0.6, True)
    return pair, mu, held, np.repeat(np.arange(n_scenes), per)


def test_the_rule_recovers_known_class_thresholds_and_scores_out_of_sample():
    pair, mu, held, scene = _trials()
    r = classwise_friction_rule(pair, mu, held, scene, pair_mu=1.0)
    assert r["thresholds"] == {"interior+interior": np.inf, "tip+tip": 0.6}
    assert r["cv_agreement"] == 1.0 and r["in_sample_agreement"] == 1.0
    # the plain rule mu* <= 1 misreads interior grasps above 1 and tip grasps in (0.6, 1]
    wrong = ((pair == "interior+interior") & (mu > 1.0)) | ((pair == "tip+tip") & (mu > 0.6) & (mu <= 1.0))
    assert np.isclose(r["plain_agreement"], 1.0 - wrong.mean())
    assert r["trials"] == len(mu) and r["folds"] == 5


def test_a_class_unseen_in_training_falls_back_to_the_pair_friction():
    pair, mu, held, scene = _trials()
    pair = pair.copy()
    only = scene == 3  # a class pair that exists in one scene only: its fold has no training example of it
    pair[only] = "edge+edge"
    held[only] = mu[only] <= 1.0
    r = classwise_friction_rule(pair, mu, held, scene, pair_mu=np.full(len(mu), 1.0))
    assert r["cv_agreement"] == 1.0  # scored with mu* <= pair friction, which is what these trials do
    assert r["thresholds"]["edge+edge"] == 1.0


def test_noisy_outcomes_cap_the_cross_validated_agreement():
    pair, mu, held, scene = _trials(seed=1)
    flip = np.random.default_rng(2).random(len(held)) < 0.2
    r = classwise_friction_rule(pair, mu, held ^ flip, scene)
    assert 0.7 < r["cv_agreement"] <= r["in_sample_agreement"] < 0.9


def test_no_trials():
    r = classwise_friction_rule(np.array([], dtype=object), np.array([]), np.array([], bool), np.array([], int))
    assert r["trials"] == 0 and np.isnan(r["cv_agreement"])


def test_by_pad_contact_counts_each_class_pair_most_trials_first():
    pair = np.array(["tip+tip", "edge+tip", "tip+tip", "tip+tip"], dtype=object)
    mu = np.array([0.2, 0.3, 0.9, np.inf])
    held = np.array([True, False, True, False])
    same = np.array([True, True, False, True])
    got = by_pad_contact(pair, mu, np.full(4, 0.5), held, same)
    assert list(got) == ["tip+tip", "edge+tip"]
    assert got["tip+tip"] == {"trials": 3, "held": 2, "analytic": 1, "analytic_held": 1, "shift_agree": 2}
    assert got["edge+tip"] == {"trials": 1, "held": 0, "analytic": 1, "analytic_held": 0, "shift_agree": 1}
