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
    return Header(stamp=Time(sec=header.stamp.sec, nanosec=header.stamp.nanosec), frame_id=header.frame_id)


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


def as_buffer(data) -> np.ndarray:
    """A message's ``uint8[]`` field (array.array, bytes, list) -> 1-D uint8 ndarray, no copy when possible."""
    if isinstance(data, (array.array, bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.uint8)
    return np.asarray(data, dtype=np.uint8).ravel()
