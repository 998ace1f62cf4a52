"""choose_candidate: the k-NN vote over key-part candidates, on hand-built votes with exact answers."""

import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.paper.vote import choose_candidate

NAMES = ["neck_shirt", "neck_tshirt", "waist", "none"]


def test_most_votes_for_its_label_wins():
    labels = ["waist", "neck_shirt"]
    votes = np.array([[2, 0, 6, 2], [7, 0, 1, 2]])
    dsum = np.array([[1.0, 0.0, 3.0, 1.0], [7.0, 0.0, 0.5, 1.0]])
    assert choose_candidate(labels, votes, dsum, NAMES) == (1, "neck_shirt", 1.0)


def test_equal_votes_smaller_mean_distance_wins():
    labels = ["waist", "neck_tshirt"]
    votes = np.array([[0, 0, 6, 4], [0, 6, 0, 4]])
    dsum = np.array([[0.0, 0.0, 3.0, 1.0], [0.0, 1.5, 0.0, 9.0]])  # means 0.5 and 0.25
    assert choose_candidate(labels, votes, dsum, NAMES) == (1, "neck_tshirt", 0.25)
    dsum[1, 1] = 6.0  # mean 1.0: now the waist
    assert choose_candidate(labels, votes, dsum, NAMES) == (0, "waist", 0.5)


def test_exact_tie_goes_to_the_first_row():
    labels = ["neck_tshirt", "waist"]
    votes = np.array([[0, 5, 0, 5], [0, 0, 5, 5]])
    dsum = np.array([[0.0, 2.5, 0.0, 1.0], [0.0, 0.0, 2.5, 1.0]])
    assert choose_candidate(labels, votes, dsum, NAMES) == (0, "neck_tshirt", 0.5)


def test_fallback_when_no_majority_is_a_key_part():
    labels = ["none", "none"]
    votes = np.array([[0, 0, 2, 8], [3, 0, 3, 4]])
    dsum = np.array([[0.0, 0.0, 0.2, 4.0], [1.5, 0.0, 0.75, 2.0]])
    # row 1: neck_shirt and waist 3 votes each, waist nearer (0.25 against 0.5)
    assert choose_candidate(labels, votes, dsum, NAMES, min_votes=3) == (1, "waist", 0.25)
    # row 0's 2 waist votes count from min_votes 2, and lose to row 1's 3
    assert choose_candidate(labels, votes, dsum, NAMES, min_votes=2) == (1, "waist", 0.25)
    assert choose_candidate(labels, votes, dsum, NAMES, min_votes=4) is None
    assert choose_candidate(labels, votes, dsum, NAMES, min_votes=0) is None  # fallback off


def test_fallback_tie_goes_to_the_first_column():
    votes = np.array([[3, 0, 3, 4]])
    dsum = np.array([[1.5, 0.0, 1.5, 2.0]])
    assert choose_candidate(["none"], votes, dsum, NAMES, min_votes=3) == (0, "neck_shirt", 0.5)


def test_a_recognised_candidate_beats_any_fallback():
    labels = ["none", "waist"]
    votes = np.array([[0, 0, 4, 6], [2, 2, 4, 2]])
    dsum = np.array(
        [[0.0, 0.0, 0.4, 3.0], [1.0, 1.0, 2.0, 1.0]]
    )  # row 0's waist is nearer (0.1 vs 0.5)
    assert choose_candidate(labels, votes, dsum, NAMES, min_votes=3) == (1, "waist", 0.5)


def test_no_candidate():
    empty = np.zeros((0, 4))
    assert choose_candidate([], empty.astype(int), empty, NAMES, min_votes=3) is None


def test_input_checks():
    votes = np.array([[0, 0, 6, 4]])
    dsum = np.zeros((1, 4))
    with pytest.raises(ValueError, match="votes"):
        choose_candidate(["waist"], votes[:, :3], dsum, NAMES)
    with pytest.raises(ValueError, match="dist_sum"):
        choose_candidate(["waist"], votes, dsum[:, :3], NAMES)
    with pytest.raises(ValueError, match="min_votes"):
        choose_candidate(["waist"], votes, dsum, NAMES, min_votes=-1)
    with pytest.raises(ValueError, match="label_names"):
        choose_candidate(["collar"], votes, dsum, NAMES)
