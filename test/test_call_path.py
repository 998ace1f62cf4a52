"""tools/call_path.py: the files a cloud's detection visits, in the order of the data flow."""

from tool_loader import load_tool

from clothgrasp_ros import write_pcd
from clothgrasp_ros.perception.warmup import warmup_cloud


def test_path_follows_the_stages(tmp_path):
    tool = load_tool("call_path")
    pcd = tmp_path / "scene.pcd"
    write_pcd(pcd, warmup_cloud((120, 160)))
    seq = tool.call_path(str(pcd), depth=8)
    assert seq[0] == "perception/pipeline.py"
    firsts = {}
    for i, f in enumerate(seq):
        firsts.setdefault(f.split("/")[1], i)
    # scene, then key part, then wrinkles, then grasp: the order of the data flow
    assert firsts["scene"] < firsts["keypart"] < firsts["wrinkles"] < firsts["grasp"]
    assert not any(f.endswith(tool.INFRASTRUCTURE) for f in seq)
    assert tool.main([str(pcd), "--depth", "0"]) == 2
