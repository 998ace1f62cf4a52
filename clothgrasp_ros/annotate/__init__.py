"""``clothgrasp annotate``: a local web page to label real frames (docs/annotate.md).

Modules
-------
frames
    :class:`~clothgrasp_ros.annotate.frames.FrameStore`: the folder's frames, their
    images, the detector's prefill, the labels written with ``save_labels``.
server
    :class:`~clothgrasp_ros.annotate.server.AnnotateApp` (pure request handler) and
    :func:`~clothgrasp_ros.annotate.server.make_server` (``ThreadingHTTPServer``).
images
    PNG encoding, the depth colour map, mask decoding, polygon simplification.
static/
    The page: plain HTML, CSS and JavaScript, no build step, no network.
"""
