"""The paper's evaluation protocol: Tables 1-3 (``clothgrasp evaluate``).

* :mod:`.metrics` -- 51 x 51 px box IoU, optimal point matching, per-sample
  scores, confusion matrix, per-class aggregation;
* :mod:`.protocol` -- stratified split, ``evaluate(samples, detect_fn)``
  (parallel with ``jobs``), the evaluate JSON of ``docs/design.md``;
* :mod:`.tables` -- the tables as Markdown / plain text, ``ours / paper``;
* :mod:`.figures` -- confusion heat map, Figure-4 panels (one detection, the
  worst failures); imports matplotlib only when called;
* :mod:`.paper` -- the published values (``None`` where not available).
"""
