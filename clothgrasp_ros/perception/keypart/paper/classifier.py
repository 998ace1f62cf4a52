"""k-NN key-part classifier (stage 7) and its model file.

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3.1: the VFH descriptor of
the region inside each candidate's contour is labelled by k-nearest neighbours
with k = 10 against the training descriptors; the label is the majority vote
of the k neighbours, and a tie is broken in favour of the tied class whose
neighbours have the smaller sum of distances.  The ``none`` class holds the
negative regions (garment areas away from the key part); a candidate labelled
``none`` is no detection.

Model file (plain data, never a pickle): one ``.npz`` written with
``np.savez_compressed`` holding

- ``descriptors``: (N, D) float64, the training descriptors;
- ``label_index``: (N,) int64 indices into ``label_names``;
- ``label_names``: (L,) unicode strings;
- ``params``: a 0-d unicode string, JSON of ``{"format_version":
  "clothgrasp-model/1", "k": .., "metric": .., "meta": {..}}``, ``meta`` being
  whatever the caller passes (e.g. the descriptor parameters).

``load`` reads it with ``allow_pickle=False``, so a file that needs pickling
(object arrays) is refused instead of run.

For the (default) euclidean metric the neighbours come from
:func:`._knn.kneighbors_euclidean`, equal to scikit-learn's brute-force
``kneighbors`` bit for bit and much faster in the pipeline (see there); other
metrics, and the small models on which scikit-learn would use a KD-tree, go
through ``sklearn.neighbors.NearestNeighbors``.
"""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np

from ...labels import KEYPART_LABELS, NONE
from ._knn import kneighbors_euclidean, row_norms_sq, sklearn_uses_brute_force

__all__ = ["KeypartClassifier", "FORMAT_VERSION"]

FORMAT_VERSION = "clothgrasp-model/1"
_KEYS = ("descriptors", "label_index", "label_names", "params")
_METRICS = ("euclidean", "manhattan", "chebyshev", "cosine")


class KeypartClassifier:
    """k-NN with majority vote and the paper's tie-break.

    Parameters
    ----------
    k : int, >= 1
        Neighbours per query (the paper: 10); ``min(k, N)`` when fewer
        training samples than ``k`` exist.
    labels : sequence of str
        Known label names, in the order of the ``votes`` columns; training
        labels not in it are appended in order of first appearance.
        Default: ``neck_shirt, neck_tshirt, waist, none``.
    metric : str
        Distance of ``sklearn.neighbors.NearestNeighbors``: ``euclidean``
        (default, what the paper's k-NN implies), ``manhattan`` (L1, natural
        for histograms), ``chebyshev`` or ``cosine``.
    meta : dict or None
        Free JSON-serialisable parameters saved with the model (e.g. the
        descriptor's voxel size, crop radius, ...).
    """

    def __init__(self, k=10, labels=KEYPART_LABELS + (NONE,), metric="euclidean", meta=None):
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"k must be an integer >= 1, got {k!r}")
        if metric not in _METRICS:
            raise ValueError(f"metric must be one of {_METRICS}, got {metric!r}")
        labels = [str(x) for x in labels]
        if len(set(labels)) != len(labels):
            raise ValueError(f"labels must be distinct, got {labels!r}")
        if meta is not None and not isinstance(meta, dict):
            raise TypeError(f"meta must be a dict or None, got {type(meta).__name__}")
        self.k = int(k)
        self.metric = metric
        self.labels = labels
        self.meta = dict(meta or {})
        self._X = None
        self._y = None
        self._nn = None

    # ------------------------------------------------------------------ fit
    @property
    def is_fitted(self):
        return self._X is not None

    @property
    def n_samples(self):
        return 0 if self._X is None else int(self._X.shape[0])

    @property
    def n_features(self):
        return None if self._X is None else int(self._X.shape[1])

    def training_set(self):
        """``(X (N, D) float64, y list of N str)``: the stored descriptors and labels (copies)."""
        if self._X is None:
            raise ValueError("the model is not fitted")
        return self._X.copy(), [self.labels[i] for i in self._y]

    def fit(self, X, y):
        """Store the training descriptors.

        Parameters
        ----------
        X : (N, D) float array, finite, N >= 1
        y : sequence of N str
        """
        X = self._check_X(X, "X", fitted=False)
        y = [str(v) for v in y]
        if len(y) != X.shape[0]:
            raise ValueError(f"y must have one label per row of X ({X.shape[0]}), got {len(y)}")
        for lab in y:
            if lab not in self.labels:
                self.labels.append(lab)
        index = {lab: i for i, lab in enumerate(self.labels)}
        self._set(X, np.array([index[v] for v in y], dtype=np.int64))
        return self

    def _set(self, X, yi):
        self._X = X
        self._y = yi
        # The fast path only where scikit-learn itself would search by brute force.
        self._fast = self.metric == "euclidean" and sklearn_uses_brute_force(
            X.shape[0], X.shape[1], self.k
        )
        self._nn = None
        if self._fast:
            self._X_sq = row_norms_sq(X)
        else:
            # scikit-learn (~0.4 s to import) only for the metrics the numba k-NN lacks
            from sklearn.neighbors import (
                NearestNeighbors,  # a heavy import, which the fast path avoids
            )

            self._X_sq = None
            self._nn = NearestNeighbors(
                n_neighbors=min(self.k, X.shape[0]), metric=self.metric
            ).fit(X)

    def _kneighbors(self, X, n_neighbors):
        """(distances (Q, n) float64, indices (Q, n) intp), equal to ``self._nn.kneighbors``."""
        if self._fast:
            return kneighbors_euclidean(X, self._X, n_neighbors, Y_sq=self._X_sq)
        return self._nn.kneighbors(X, n_neighbors=n_neighbors)

    def _check_X(self, X, name, fitted=True):
        try:
            X = np.asarray(X, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name} must be a numeric (N, D) array: {exc}") from None
        if X.ndim != 2 or X.shape[0] < (0 if fitted else 1) or X.shape[1] < 1:
            raise ValueError(f"{name} must be a non-empty (N, D) array, got shape {X.shape}")
        if not np.isfinite(X).all():
            raise ValueError(f"{name} must be finite (no NaN or inf)")
        if fitted:
            if self._X is None:
                raise ValueError("the classifier is not fitted: call fit() or load() first")
            if X.shape[1] != self._X.shape[1]:
                raise ValueError(
                    f"{name} must have {self._X.shape[1]} columns (the training "
                    f"descriptor size), got {X.shape[1]}"
                )
        return np.ascontiguousarray(X)

    # -------------------------------------------------------------- predict
    def predict_with_scores(self, X):
        """Labels with the vote details.

        Parameters
        ----------
        X : (Q, D) float array

        Returns
        -------
        labels : list of Q str
            The majority label of the ``min(k, N)`` nearest training
            descriptors; among classes tied on votes, the one whose
            neighbours' distances sum smallest (the paper's rule); a remaining
            exact tie goes to the class listed first in ``self.labels``.
        distances : (Q, L) float64
            Per class (columns = ``self.labels``), the summed distance of that
            class's neighbours among the k (0 where it has none).
        votes : (Q, L) int64
            Per class, its number of neighbours among the k.
        """
        X = self._check_X(X, "X")
        if X.shape[0] == 0:
            L = len(self.labels)
            return [], np.zeros((0, L), np.float64), np.zeros((0, L), np.int64)
        dist, ind = self._kneighbors(X, min(self.k, self._X.shape[0]))
        return self._vote(dist, ind)

    def _vote(self, dist, ind):
        L = len(self.labels)
        Q = dist.shape[0]
        votes = np.zeros((Q, L), dtype=np.int64)
        dsum = np.zeros((Q, L), dtype=np.float64)
        cls = self._y[ind]  # (Q, k)
        rows = np.repeat(np.arange(Q), cls.shape[1])
        np.add.at(votes, (rows, cls.ravel()), 1)
        np.add.at(dsum, (rows, cls.ravel()), dist.ravel())
        best = votes.max(axis=1, keepdims=True)
        tied = votes == best
        # Among the tied classes, the smallest summed distance; np.argmin
        # takes the first (lowest label index) on an exact tie.
        key = np.where(tied, dsum, np.inf)
        choice = np.argmin(key, axis=1)
        return [self.labels[c] for c in choice], dsum, votes

    def predict(self, X):
        """Labels only: ``predict_with_scores(X)[0]`` (list of str)."""
        return self.predict_with_scores(X)[0]

    def leave_one_out(self):
        """Labels of the training descriptors, each voted by the others.

        The training-set confusion matrix of ``clothgrasp train``: each
        descriptor's own entry is left out of its ``min(k, N - 1)`` neighbours.

        Returns
        -------
        list of N str
        """
        if self._X is None:
            raise ValueError("the classifier is not fitted")
        n = self._X.shape[0]
        if n < 2:
            raise ValueError("leave-one-out needs at least 2 training descriptors")
        k = min(self.k, n - 1)
        dist, ind = self._kneighbors(self._X, k + 1)
        own = ind == np.arange(n)[:, None]
        # Drop each row's own entry; where duplicates hid it, drop the farthest.
        drop = np.where(own.any(axis=1), own.argmax(axis=1), k)
        keep = np.ones_like(own)
        keep[np.arange(n), drop] = False
        return self._vote(dist[keep].reshape(n, k), ind[keep].reshape(n, k))[0]

    # ------------------------------------------------------------ save/load
    def params(self):
        return {
            "format_version": FORMAT_VERSION,
            "k": self.k,
            "metric": self.metric,
            "meta": self.meta,
        }

    def save(self, path):
        """Write the model to one ``.npz`` file (``path`` as given; numpy appends
        ``.npz`` when it is missing)."""
        if self._X is None:
            raise ValueError("the classifier is not fitted: nothing to save")
        try:
            params = json.dumps(self.params(), sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"meta must be JSON-serialisable: {exc}") from None
        np.savez_compressed(
            os.fspath(path),
            descriptors=self._X,
            label_index=self._y,
            label_names=np.array(self.labels, dtype=np.str_),
            params=np.array(params, dtype=np.str_),
        )

    @classmethod
    def load(cls, path):
        """Read a model written by :meth:`save`.

        Raises
        ------
        OSError
            The file cannot be opened (missing, permission).
        ValueError
            Naming the file and the reason: not an npz archive / corrupt,
            an array that needs pickling, a missing key, wrong shapes or
            dtypes, bad JSON, another format version.
        """
        path = os.fspath(path)

        def bad(reason):
            return ValueError(f"{path}: not a valid clothgrasp model: {reason}")

        if not os.path.exists(path):
            raise FileNotFoundError(f"{path}: no such model file")
        try:
            z = np.load(path, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise bad("not an .npz archive")
            with z:
                missing = [k for k in _KEYS if k not in z.files]
                if missing:
                    raise bad(f"missing arrays {missing}")
                arrays = {k: z[k] for k in _KEYS}
        except ValueError as exc:
            if str(exc).startswith(path):
                raise
            # numpy raises ValueError for object arrays under allow_pickle=False
            raise bad(f"unreadable array ({exc})") from None
        except (zipfile.BadZipFile, EOFError, OSError, KeyError) as exc:
            raise bad(f"corrupt file ({type(exc).__name__}: {exc})") from None
        p = arrays["params"]
        if p.dtype.kind != "U" or p.ndim != 0:
            raise bad("params must be a 0-d unicode string")
        try:
            params = json.loads(str(p))
        except json.JSONDecodeError as exc:
            raise bad(f"params is not JSON ({exc})") from None
        if not isinstance(params, dict):
            raise bad("params must be a JSON object")
        version = params.get("format_version")
        if version != FORMAT_VERSION:
            raise bad(f"format version {version!r}, expected {FORMAT_VERSION!r}")
        X, yi, names = arrays["descriptors"], arrays["label_index"], arrays["label_names"]
        if X.dtype != np.float64 or X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
            raise bad(
                f"descriptors must be a non-empty (N, D) float64 array, got {X.dtype} {X.shape}"
            )
        if not np.isfinite(X).all():
            raise bad("descriptors hold NaN or inf")
        if yi.dtype != np.int64 or yi.shape != (X.shape[0],):
            raise bad(f"label_index must be ({X.shape[0]},) int64, got {yi.dtype} {yi.shape}")
        if names.dtype.kind != "U" or names.ndim != 1 or len(names) < 1:
            raise bad("label_names must be a 1-D unicode array")
        if yi.min() < 0 or yi.max() >= len(names):
            raise bad("label_index out of range of label_names")
        try:
            model = cls(
                k=params.get("k"),
                labels=[str(s) for s in names],
                metric=params.get("metric"),
                meta=params.get("meta") or {},
            )
        except (TypeError, ValueError) as exc:
            raise bad(f"bad params ({exc})") from None
        model._set(np.ascontiguousarray(X), yi)
        return model
