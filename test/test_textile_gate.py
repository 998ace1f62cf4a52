"""The textile gate's shape features on hand-built masks."""

import numpy as np
import pytest

from clothgrasp_ros.perception.textile_gate import ShapeFeatures, is_textile, shape_features


def test_rectangle_is_a_textile_and_holes_are_filled():
    m = np.zeros((40, 60), bool)
    m[10:30, 10:50] = True  # 20 x 40 px
    m[15:20, 20:25] = False  # an opening inside: filled
    f = shape_features(m)
    assert f.area == 800.0
    assert f.solidity == pytest.approx(1.0)
    assert f.rectangularity == pytest.approx(1.0)
    assert f.defects == 0 and f.max_defect == pytest.approx(0.0, abs=1e-3)
    assert is_textile(f)


def test_u_shape_like_pants_is_not():
    m = np.zeros((50, 50), bool)
    m[5:45, 5:45] = True  # 40 x 40
    m[5:35, 20:30] = False  # a gap 10 px wide, 30 px deep, open at the top
    f = shape_features(m)
    assert f.area == 1600 - 300
    assert f.solidity == pytest.approx(1300 / 1600)
    assert f.max_defect == pytest.approx(30 / np.sqrt(1300), abs=0.03)
    assert f.defects == 1
    assert not is_textile(f)
    # a gate that accepts any defect still wants the solidity
    assert not is_textile(f, max_defect=1.0)
    assert is_textile(f, min_solidity=0.8, max_defect=1.0)


def test_largest_outline_only_and_empty_mask():
    m = np.zeros((30, 30), bool)
    m[2:12, 2:12] = True  # 100 px
    m[20:22, 20:22] = True  # 4 px speck, ignored
    assert shape_features(m).area == 100.0
    empty = shape_features(np.zeros((5, 5), bool))
    assert empty == ShapeFeatures(0.0, 0.0, 0.0, 0, 0.0) and not is_textile(empty)
    with pytest.raises(ValueError, match="2-D"):
        shape_features(np.zeros(5, bool))
    with pytest.raises(TypeError, match="ShapeFeatures"):
        is_textile({"solidity": 1.0})
