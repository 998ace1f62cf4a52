"""The paper's method as pure functions: arrays in, arrays out.

No module here imports rclpy, msg_adapters, io or nodes.  Laid out by stage, in the order of
the data flow: :mod:`.scene` (stages 1-2, the immutable :class:`~.results.Frame`),
:mod:`.keypart` (stages 3-7, the key-part detector seam and the paper's detector),
:mod:`.wrinkles` (stages 8-10) and :mod:`.grasp` (stage 11), composed by :mod:`.pipeline`.
"""
