"""The net's model file: an ONNX graph with its metadata, run through ``cv2.dnn``.

The file is one ONNX model (weights embedded, opset 17) whose
``metadata_props`` hold the key :data:`META_KEY` with a JSON object:
``format`` (:data:`FORMAT`), ``version`` (:data:`FORMAT_VERSION`),
``channels`` (the names of its inputs, in order: any distinct ones of
:data:`.channels.CHANNELS`) and ``classes`` (names, in order), ``resolution`` ((width,
height) of the input), ``mean`` and ``std`` (per channel: the input is
``(x - mean) / std``), optionally ``garments`` (a net with a garment head:
the names of its second output ``garment``, :data:`.channels.GARMENTS`), ``arch`` (how the trainer rebuilds it) and
``trained`` (what it was trained on).  The metadata is read and written
here with a few lines of protobuf (a repeated field appended to a message
is part of it), so neither reading nor writing needs the ``onnx`` package.

A file whose metadata names other classes or version than this detector's,
or a channel it cannot compute, is refused, naming the file and what differs.
"""

from __future__ import annotations

import json
import os
import threading
from importlib import resources
from typing import Optional

import cv2
import numpy as np

from .channels import CHANNELS, CLASSES, GARMENTS

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "META_KEY",
    "NetModel",
    "bundled_net_path",
    "read_metadata",
    "append_metadata",
    "input_shape",
    "load_net",
]

FORMAT = "clothgrasp-keypart-net"
FORMAT_VERSION = 1
#: The ``metadata_props`` key of the net's JSON metadata.
META_KEY = "clothgrasp_net"
_METADATA_FIELD = 14  # ModelProto.metadata_props


def bundled_net_path() -> str:
    """Path of the net shipped with the package (``clothgrasp_ros/data/keypart_net.onnx``)."""
    return str(resources.files("clothgrasp_ros") / "data" / "keypart_net.onnx")


def _varint(buf: bytes, i: int):
    shift = value = 0
    while True:
        if i >= len(buf):
            raise ValueError("truncated varint")
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            return value, i
        shift += 7


def _encode_varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _fields(buf: bytes):
    """(field number, wire type, value) of each top-level field of a protobuf message."""
    i = 0
    while i < len(buf):
        tag, i = _varint(buf, i)
        num, wt = tag >> 3, tag & 7
        if wt == 0:
            val, i = _varint(buf, i)
        elif wt == 1:
            val, i = buf[i : i + 8], i + 8
        elif wt == 2:
            n, i = _varint(buf, i)
            val, i = buf[i : i + n], i + n
        elif wt == 5:
            val, i = buf[i : i + 4], i + 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wt}")
        if i > len(buf):
            raise ValueError("truncated field")
        yield num, wt, val


def read_metadata(data: bytes) -> dict:
    """The ``metadata_props`` of a serialized ONNX model, as {key: value str}.

    Raises
    ------
    ValueError
        The bytes are not a protobuf message.
    """
    props = {}
    for num, wt, val in _fields(data):
        if num == _METADATA_FIELD and wt == 2:
            entry = {n: bytes(v).decode("utf-8") for n, w, v in _fields(val) if w == 2}
            props[entry.get(1, "")] = entry.get(2, "")
    return props


def _first(buf: bytes, number: int) -> Optional[bytes]:
    """The first length-delimited field ``number`` of a protobuf message, or None."""
    return next((bytes(v) for n, w, v in _fields(buf) if n == number and w == 2), None)


def input_shape(data: bytes) -> Optional[tuple]:
    """The dims of the first graph input of a serialized ONNX model (None where one has no
    fixed value), or None when the model has no input with a shape.

    (``cv2.dnn`` runs a graph on an input of the wrong number of channels without a word,
    so the loader reads the declared shape.)
    """
    # ModelProto.graph (7) -> GraphProto.input (11) -> ValueInfoProto.type (2)
    # -> TypeProto.tensor_type (1) -> Tensor.shape (2)
    msg = data
    for number in (7, 11, 2, 1, 2):
        msg = _first(msg, number)
        if msg is None:
            return None
    dims = []
    for n, w, dim in _fields(msg):
        if n == 1 and w == 2:  # TensorShapeProto.dim: dim_value (1, varint) or dim_param
            vals = [v for k, t, v in _fields(dim) if k == 1 and t == 0]
            dims.append(int(vals[0]) if vals else None)
    return tuple(dims)


def append_metadata(data: bytes, key: str, value: str) -> bytes:
    """``data`` (a serialized ONNX model) with the metadata entry ``key: value`` appended."""

    def ld(num: int, payload: bytes) -> bytes:
        return _encode_varint(num << 3 | 2) + _encode_varint(len(payload)) + payload

    entry = ld(1, key.encode("utf-8")) + ld(2, value.encode("utf-8"))
    return bytes(data) + ld(_METADATA_FIELD, entry)


class NetModel:
    """A loaded net: its ``cv2.dnn`` network and its metadata.

    Parameters
    ----------
    data : bytes
        The ONNX file's bytes.
    source : str
        The file's name (or a description), for messages.

    Attributes
    ----------
    meta : dict
        The JSON metadata (see the module docstring).
    resolution : (int, int)
        (width, height) of the input.
    channels : tuple of str
        Its input channels, in order (what :func:`.channels.frame_channels` is asked for).
    mean, std : (C,) float32

    Raises
    ------
    ValueError
        Naming ``source``: no net metadata, another format, version, channels
        or classes, or a graph OpenCV cannot read.
    """

    def __init__(self, data: bytes, source: str = "<net>"):
        self.data = bytes(data)
        self.source = source
        try:
            props = read_metadata(self.data)
        except ValueError as exc:
            raise ValueError(f"{source}: not an ONNX model ({exc})") from None
        if META_KEY not in props:
            raise ValueError(f"{source}: not a clothgrasp key-part net (no {META_KEY} metadata)")
        try:
            meta = json.loads(props[META_KEY])
        except json.JSONDecodeError as exc:
            raise ValueError(f"{source}: malformed {META_KEY} metadata ({exc.msg})") from None
        check_metadata(meta, source)
        self.meta = meta
        self.resolution = (int(meta["resolution"][0]), int(meta["resolution"][1]))
        self.channels = tuple(meta["channels"])
        self.mean = np.asarray(meta["mean"], np.float32)
        self.std = np.asarray(meta["std"], np.float32)
        #: The garment head's class names (:data:`.channels.GARMENTS`), () without one.
        self.garments = tuple(meta.get("garments") or ())
        self._outputs = ["scores"] + (["garment"] if self.garments else [])
        try:
            self.net = cv2.dnn.readNetFromONNX(np.frombuffer(self.data, np.uint8))
        except cv2.error as exc:
            raise ValueError(f"{source}: OpenCV cannot read the net ({exc})") from None
        self._lock = threading.Lock()  # a cv2.dnn.Net runs one forward pass at a time
        # the graph's declared input, then one pass on zeros (a few ms): a net whose input
        # or output is not what its metadata says is refused here, not on the first frame
        w, h = self.resolution
        declared = input_shape(self.data)
        want = [(1, len(CLASSES), h, w)] + ([(1, len(GARMENTS))] if self.garments else [])
        try:
            got = [
                o.shape
                for o in self.forward_all(np.zeros((1, len(self.channels), h, w), np.float32))
            ]
        except cv2.error:
            got = None
        if declared != (1, len(self.channels), h, w) or got != want:
            raise ValueError(
                f"{source}: the net's graph does not take its metadata's {len(self.channels)} "
                f"channels at {w} x {h} to {len(CLASSES)} class scores"
                + (f" and {len(GARMENTS)} garment scores" if self.garments else "")
                + f" (its input {declared}, its outputs {got})"
            )

    def normalise(self, channels: np.ndarray) -> np.ndarray:
        """(1, C, h, w) float32 net input of (C, h, w) raw channels."""
        x = (channels - self.mean[:, None, None]) / self.std[:, None, None]
        return np.ascontiguousarray(x[None], np.float32)

    def forward(self, x: np.ndarray) -> np.ndarray:
        """(1, K, h, w) float32 class scores (logits) of a normalised (1, C, h, w) input."""
        return self.forward_all(x)[0]

    def forward_all(self, x: np.ndarray):
        """``[scores]``, or ``[scores, garment]`` for a net with a garment head: the (1, K,
        h, w) class and (1, G) garment scores (logits) of a normalised (1, C, h, w) input."""
        with self._lock:
            self.net.setInput(x)
            return [np.asarray(o, np.float32) for o in self.net.forward(self._outputs)]

    def probabilities(self, channels: np.ndarray) -> np.ndarray:
        """(K, h, w) float32 softmax of the scores of (C, h, w) raw channels."""
        return self.outputs(channels)[0]

    def outputs(self, channels: np.ndarray):
        """``(prob, garment)`` of (C, h, w) raw channels: the (K, h, w) float32 softmax of
        the class scores, and the (G,) float32 softmax of the garment scores (None for a
        net without a garment head)."""
        outs = self.forward_all(self.normalise(channels))
        prob = _softmax(outs[0][0], axis=0)
        return prob, (_softmax(outs[1][0], axis=0) if len(outs) > 1 else None)


def _softmax(z: np.ndarray, axis: int) -> np.ndarray:
    z = z - z.max(axis=axis, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=axis, keepdims=True)


def check_metadata(meta, source: str) -> None:
    """Refuse net metadata this detector cannot use (ValueError naming ``source`` and what differs)."""
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ValueError(f"{source}: not a clothgrasp key-part net (format {FORMAT!r} expected)")
    if meta.get("version") != FORMAT_VERSION:
        raise ValueError(
            f"{source}: net format version {meta.get('version')!r}, this detector reads "
            f"version {FORMAT_VERSION}"
        )
    have = tuple(meta.get("classes") or ())
    if have != tuple(CLASSES):
        raise ValueError(
            f"{source}: net classes {list(have)} differ from this detector's {list(CLASSES)}"
        )
    chans = meta.get("channels")
    if not isinstance(chans, list) or not chans or not all(isinstance(c, str) for c in chans):
        raise ValueError(
            f"{source}: net channels must be a non-empty list of names, got {chans!r}"
        )
    unknown = [c for c in chans if c not in CHANNELS]
    if unknown or len(set(chans)) != len(chans):
        raise ValueError(
            f"{source}: net channels {chans} are not distinct names of this detector's "
            f"{list(CHANNELS)}" + (f" (unknown: {unknown})" if unknown else "")
        )
    res = meta.get("resolution")
    if not (isinstance(res, list) and len(res) == 2 and all(isinstance(v, int) for v in res)):
        raise ValueError(f"{source}: net resolution must be [width, height], got {res!r}")
    if res[0] % 8 or res[1] % 8 or min(res) < 8:
        raise ValueError(f"{source}: net resolution {res} must be multiples of 8")
    for key in ("mean", "std"):
        vals = meta.get(key)
        if not (isinstance(vals, list) and len(vals) == len(chans)):
            raise ValueError(
                f"{source}: net {key} must have {len(chans)} values (one a channel), got {vals!r}"
            )
    if min(meta["std"]) <= 0:
        raise ValueError(f"{source}: net std must be > 0, got {meta['std']}")
    garments = meta.get("garments")
    if garments is not None and tuple(garments) != tuple(GARMENTS):
        raise ValueError(
            f"{source}: net garment classes {garments!r} differ from this detector's "
            f"{list(GARMENTS)}"
        )


def load_net(path: Optional[str] = None) -> NetModel:
    """Read a net file (default: the bundled one).

    Raises
    ------
    ValueError
        Naming the file: missing bundled net, or one :class:`NetModel` refuses.
    OSError
        The file cannot be read.
    """
    path = os.fspath(path) if path else bundled_net_path()
    if not os.path.isfile(path) and path == bundled_net_path():
        raise ValueError(
            f"{path}: no bundled key-part net; train one (clothgrasp train --detector net) "
            f"and set model_path"
        )
    with open(path, "rb") as fh:
        return NetModel(fh.read(), path)


def as_net(net) -> NetModel:
    """A net given as a file, ``"bundled"``, a :class:`NetModel` or a trained net (its ``model``).

    Raises
    ------
    ValueError
        Naming the file: not a net this version reads.
    OSError
        The file cannot be read.
    """
    if isinstance(getattr(net, "model", None), NetModel):
        return net.model
    if isinstance(net, NetModel):
        return net
    return load_net(None if net == "bundled" else net)
