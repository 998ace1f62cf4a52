import json
import pickle

import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.paper.classifier import FORMAT_VERSION, KeypartClassifier


def _clusters():
    # Three tight clusters on a line, 4 points each.
    X, y = [], []
    for lab, cx in (("neck_shirt", 0.0), ("waist", 10.0), ("none", 20.0)):
        for dy in (-0.1, 0.0, 0.1, 0.2):
            X.append([cx, dy])
            y.append(lab)
    return np.array(X), y


def test_majority_vote_known_votes():
    X, y = _clusters()
    clf = KeypartClassifier(k=5).fit(X, y)
    labels, dsum, votes = clf.predict_with_scores([[0.0, 0.0], [10.0, 0.0], [19.0, 0.0]])
    assert labels == ["neck_shirt", "waist", "none"]
    L = clf.labels
    assert L[:4] == ["neck_shirt", "neck_tshirt", "waist", "none"]
    # (0, 0): 4 neck_shirt + the nearest waist point (10, 0).
    np.testing.assert_array_equal(votes[0], [4, 0, 1, 0])
    assert dsum[0, L.index("waist")] == pytest.approx(10.0)
    assert dsum[0, L.index("neck_shirt")] == pytest.approx(0.1 + 0.0 + 0.1 + 0.2)
    assert votes.sum(axis=1).tolist() == [5, 5, 5]
    assert clf.predict([[9.0, 0.0]]) == ["waist"]


def test_tie_broken_by_smaller_summed_distance():
    # k = 4: two neck_tshirt points at distance 1 and 3, two waist points at 2 and 2.5:
    # votes tie 2 : 2; sums 4.0 vs 4.5 -> neck_tshirt.  Move one waist point closer
    # (1.4): sums 4.0 vs 3.9 -> waist.
    X = np.array([[1.0, 0], [3.0, 0], [-2.0, 0], [-2.5, 0], [50.0, 0]])
    y = ["neck_tshirt", "neck_tshirt", "waist", "waist", "none"]
    clf = KeypartClassifier(k=4).fit(X, y)
    labels, dsum, votes = clf.predict_with_scores([[0.0, 0.0]])
    assert labels == ["neck_tshirt"]
    L = clf.labels
    assert votes[0, L.index("neck_tshirt")] == 2 and votes[0, L.index("waist")] == 2
    assert dsum[0, L.index("neck_tshirt")] == pytest.approx(4.0)
    assert dsum[0, L.index("waist")] == pytest.approx(4.5)
    X[3] = [-1.4, 0]
    assert KeypartClassifier(k=4).fit(X, y).predict([[0.0, 0.0]]) == ["waist"]


def test_exact_tie_goes_to_first_listed_label():
    X = np.array([[1.0, 0.0], [-1.0, 0.0]])
    clf = KeypartClassifier(k=2).fit(X, ["waist", "neck_shirt"])
    assert clf.predict([[0.0, 0.0]]) == ["neck_shirt"]  # listed before waist


def test_fewer_samples_than_k_and_unknown_label_appended():
    clf = KeypartClassifier(k=10).fit([[0.0], [1.0], [5.0]], ["none", "none", "collar"])
    labels, dsum, votes = clf.predict_with_scores([[4.0]])
    assert votes.sum() == 3
    assert labels == ["none"]
    assert clf.labels[-1] == "collar"
    assert clf.predict_with_scores(np.empty((0, 1)))[0] == []


def test_metric_parameter():
    # L1 and L2 disagree: query (0,0); A at (1.5, 0) (L1 1.5, L2 1.5), B at (1, 1) (L1 2, L2 1.41).
    X = np.array([[1.5, 0.0], [1.0, 1.0]])
    y = ["waist", "neck_shirt"]
    assert KeypartClassifier(k=1).fit(X, y).predict([[0.0, 0.0]]) == ["neck_shirt"]
    assert KeypartClassifier(k=1, metric="manhattan").fit(X, y).predict([[0.0, 0.0]]) == ["waist"]


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    X = rng.random((40, 308))
    y = [["neck_shirt", "neck_tshirt", "waist", "none"][i % 4] for i in range(40)]
    meta = {"voxel_size": 0.005, "crop_radius": 40, "descriptor": "vfh-pcl"}
    clf = KeypartClassifier(k=7, metric="manhattan", meta=meta).fit(X, y)
    path = tmp_path / "model.npz"
    clf.save(path)
    with np.load(path, allow_pickle=False) as z:
        assert sorted(z.files) == ["descriptors", "label_index", "label_names", "params"]
        params = json.loads(str(z["params"]))
    assert params == {
        "format_version": FORMAT_VERSION,
        "k": 7,
        "metric": "manhattan",
        "meta": meta,
    }
    back = KeypartClassifier.load(path)
    assert back.k == 7 and back.metric == "manhattan" and back.meta == meta
    assert back.labels == clf.labels
    Q = rng.random((15, 308))
    a, da, va = clf.predict_with_scores(Q)
    b, db, vb = back.predict_with_scores(Q)
    assert a == b
    np.testing.assert_array_equal(da, db)
    np.testing.assert_array_equal(va, vb)


def _write(path, **arrays):
    np.savez(path, **arrays)


def _good_arrays():
    return dict(
        descriptors=np.zeros((3, 2)),
        label_index=np.array([0, 1, 0], np.int64),
        label_names=np.array(["none", "waist"]),
        params=np.array(
            json.dumps(
                {"format_version": FORMAT_VERSION, "k": 10, "metric": "euclidean", "meta": {}}
            )
        ),
    )


def test_good_hand_written_file_loads(tmp_path):
    p = tmp_path / "m.npz"
    _write(p, **_good_arrays())
    assert KeypartClassifier.load(p).predict([[0.0, 0.0]]) == ["none"]


@pytest.mark.parametrize(
    "change,reason",
    [
        (
            dict(params=np.array(json.dumps({"format_version": "clothgrasp-model/0", "k": 10}))),
            "format version",
        ),
        (dict(params=np.array("{not json")), "JSON"),
        (dict(descriptors=np.zeros((3, 2), np.float32)), "descriptors"),
        (dict(descriptors=np.zeros((4, 2))), "label_index"),
        (dict(label_index=np.array([0, 5, 0], np.int64)), "out of range"),
        (dict(label_names=np.array([1, 2])), "label_names"),
        (
            dict(params=np.array(json.dumps({"format_version": FORMAT_VERSION, "k": 0}))),
            "bad params",
        ),
    ],
)
def test_bad_contents_are_value_errors(tmp_path, change, reason):
    a = _good_arrays()
    a.update(change)
    p = tmp_path / "m.npz"
    _write(p, **a)
    with pytest.raises(ValueError, match=reason) as exc:
        KeypartClassifier.load(p)
    assert str(p) in str(exc.value)


def test_missing_key_and_corrupt_files(tmp_path):
    a = _good_arrays()
    del a["params"]
    p = tmp_path / "m.npz"
    _write(p, **a)
    with pytest.raises(ValueError, match="missing"):
        KeypartClassifier.load(p)
    # Truncated zip.
    _write(p, **_good_arrays())
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=str(p)):
        KeypartClassifier.load(p)
    # Text garbage.
    p.write_bytes(b"hello, I am not a model\n" * 10)
    with pytest.raises(ValueError, match=str(p)):
        KeypartClassifier.load(p)
    # A plain .npy array.
    q = tmp_path / "x.npy"
    np.save(q, np.zeros(3))
    with pytest.raises(ValueError, match="npz"):
        KeypartClassifier.load(q)
    with pytest.raises(FileNotFoundError):
        KeypartClassifier.load(tmp_path / "absent.npz")


class _Boom:
    def __reduce__(self):
        return (_explode, ())


def _explode():  # pragma: no cover - must never run
    raise RuntimeError("unpickled!")


def test_loading_never_unpickles(tmp_path):
    # An object array in the npz and a raw pickle file: both refused, never run.
    a = _good_arrays()
    a["label_names"] = np.array([_Boom(), _Boom()], dtype=object)
    p = tmp_path / "m.npz"
    np.savez(p, **a)
    with pytest.raises(ValueError, match=str(p)):
        KeypartClassifier.load(p)
    q = tmp_path / "m.pkl"
    q.write_bytes(pickle.dumps(_Boom()))
    with pytest.raises(ValueError, match=str(q)):
        KeypartClassifier.load(q)


def test_classifier_input_checks():
    with pytest.raises(ValueError, match="k"):
        KeypartClassifier(k=0)
    with pytest.raises(ValueError, match="metric"):
        KeypartClassifier(metric="chi2")
    with pytest.raises(ValueError, match="y"):
        KeypartClassifier().fit([[0.0]], ["a", "b"])
    with pytest.raises(ValueError, match="X"):
        KeypartClassifier().fit(np.empty((0, 3)), [])
    with pytest.raises(ValueError, match="finite"):
        KeypartClassifier().fit([[np.nan]], ["a"])
    with pytest.raises(ValueError, match="not fitted"):
        KeypartClassifier().predict([[0.0]])
    clf = KeypartClassifier().fit([[0.0, 1.0]], ["none"])
    with pytest.raises(ValueError, match="columns"):
        clf.predict([[0.0]])
    with pytest.raises(ValueError, match="not fitted"):
        KeypartClassifier().save("/tmp/never.npz")


def test_leave_one_out_drops_each_descriptor_itself():
    # Two tight clusters and one outlier of class "waist" inside the "none" cluster:
    # with itself left out, the outlier is out-voted; everything else keeps its label.
    X = np.array(
        [[0.0, 0.0], [0.1, 0.0], [0.0, 0.1], [0.05, 0.05], [5.0, 5.0], [5.1, 5.0], [5.0, 5.1]]
    )
    y = ["none", "none", "none", "waist", "neck_shirt", "neck_shirt", "neck_shirt"]
    clf = KeypartClassifier(k=3).fit(X, y)
    assert clf.leave_one_out() == [
        "none",
        "none",
        "none",
        "none",
        "neck_shirt",
        "neck_shirt",
        "neck_shirt",
    ]
    # k=1: predict() on the training set finds each point itself, leave-one-out its neighbour
    clf1 = KeypartClassifier(k=1).fit(X, y)
    assert clf1.predict(X[3:4]) == ["waist"]
    assert clf1.leave_one_out()[3] == "none"
    with pytest.raises(ValueError):
        KeypartClassifier(k=3).leave_one_out()
