"""Small shared helpers of the adapters (no algorithm)."""

from __future__ import annotations

import array

import numpy as np
from builtin_interfaces.msg import Time
from std_msgs.msg import Header


def copy_header(header) -> Header:
    """A new ``std_msgs/Header`` with the same stamp and frame_id (inputs are never shared)."""
    if header is None:
        return Header()
    if not isinstance(header, Header):
        raise TypeError(f"header must be a std_msgs.msg.Header, got {type(header).__name__}")
    return Header(
        stamp=Time(sec=header.stamp.sec, nanosec=header.stamp.nanosec), frame_id=header.frame_id
    )


def header_key(header) -> tuple:
    """``(sec, nanosec, frame_id)`` of a ``std_msgs/Header``: what identifies one frame across topics."""
    return (int(header.stamp.sec), int(header.stamp.nanosec), header.frame_id)


def stamp_ns(header) -> int:
    """A header's stamp in integer nanoseconds (``builtin_interfaces/Time`` sec * 10^9 + nanosec)."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def to_byte_array(buf) -> array.array:
    """Bytes-like -> ``array.array('B')``, the type rosidl stores ``uint8[]`` in.

    Assigning an ``array.array('B')`` to a message field stores it without the
    per-element conversion a ``bytes`` value can get.
    """
    if isinstance(buf, np.ndarray):
        buf = np.ascontiguousarray(buf).reshape(-1).view(np.uint8)
    out = array.array("B")
    out.frombytes(memoryview(buf).cast("B"))
    return out


def row_buffer(msg, kind: str, step_field: str, unit: str, unit_bytes: int) -> np.ndarray:
    """The ``data`` of a message made of ``height`` rows of ``step_field`` bytes, checked against its geometry.

    Parameters
    ----------
    msg : sensor_msgs.msg.Image or PointCloud2
    kind : str
        The message type in the error messages.
    step_field : str
        The field holding the bytes of one row (``step``, ``row_step``).
    unit, unit_bytes : str, int
        What a row's ``width`` counts and its size (a pixel, a point).

    Raises
    ------
    ValueError
        A row shorter than ``width`` units, or ``data`` not ``height`` rows long.
    """
    h, w, step = int(msg.height), int(msg.width), int(getattr(msg, step_field))
    if step < w * unit_bytes:
        raise ValueError(
            f"{kind}.{step_field} {step} < width * {unit} = {w} * {unit_bytes} = {w * unit_bytes}"
        )
    buf = as_buffer(msg.data)
    if buf.size != h * step:
        raise ValueError(
            f"{kind}.data has {buf.size} bytes, expected height * {step_field} = {h} * {step} = "
            f"{h * step}"
        )
    return buf


def as_buffer(data) -> np.ndarray:
    """A message's ``uint8[]`` field (array.array, bytes, list) -> 1-D uint8 ndarray, no copy when possible."""
    if isinstance(data, (array.array, bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.uint8)
    return np.asarray(data, dtype=np.uint8).ravel()
