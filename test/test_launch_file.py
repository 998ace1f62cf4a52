"""launch/clothgrasp.launch.py and setup.py against the package they launch and install.

The pip wheels of ROS 2 have no ``launch``/``launch_ros``, so the file runs
here against stand-ins that record what it builds (it imports the package's
own ``clothgrasp_ros.nodes.names``, as it does when installed); the checks are
that every executable, node name, parameter, remapped topic and installed file
it names exists in this package."""

import fnmatch
import importlib.util
import re
import runpy
import sys
import types
from pathlib import Path

import pytest
import setuptools
import yaml

from clothgrasp_ros.nodes import names as N

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / "launch" / "clothgrasp.launch.py"


class _Recorded:
    """Stand-in for a launch class: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _fake_launch_modules():
    names = {
        "launch": ["LaunchDescription"],
        "launch.actions": ["DeclareLaunchArgument", "SetEnvironmentVariable"],
        "launch.conditions": ["LaunchConfigurationNotEquals"],
        "launch.substitutions": ["LaunchConfiguration", "PathJoinSubstitution"],
        "launch_ros": [],
        "launch_ros.actions": ["Node"],
        "launch_ros.parameter_descriptions": ["ParameterValue"],
        "launch_ros.substitutions": ["FindPackageShare"],
    }
    modules = {}
    for module, classes in names.items():
        m = types.ModuleType(module)
        for cls in classes:
            setattr(m, cls, type(cls, (_Recorded,), {}))
        modules[module] = m
    return modules


@pytest.fixture
def description(monkeypatch):
    for name, module in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("clothgrasp_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _of(entities, cls):
    return [e for e in entities if type(e).__name__ == cls]


def _setup_kwargs(monkeypatch):
    """What setup.py passes to ``setuptools.setup`` (run as pip runs it, with a recording ``setup``)."""
    got = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: got.update(kwargs))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(ROOT / "setup.py"), run_name="__main__")
    return got


def _console_scripts(monkeypatch) -> dict:
    """executable -> "module:function" of setup.py's entry points."""
    items = _setup_kwargs(monkeypatch)["entry_points"]["console_scripts"]
    return dict(re.split(r"\s*=\s*", s) for s in items)


def test_setup_installs_every_executable_of_the_graph(monkeypatch):
    scripts = _console_scripts(monkeypatch)
    assert scripts == {
        "clothgrasp": "clothgrasp_ros.cli:main",
        **{exe: f"{module}:main" for exe, module in N.EXECUTABLES.items()},
    }
    assert set(N.EXECUTABLES) == {
        "replay_node",
        "keypart_node",
        "wrinkle_node",
        "grasp_node",
        "clothgrasp_bringup",
    }
    for module in N.EXECUTABLES.values():  # each entry point's module exists and has main()
        path = ROOT / (module.replace(".", "/") + ".py")
        assert "\ndef main(" in path.read_text(), module


def _substituted_path(sub):
    """'share/<rest>' for PathJoinSubstitution([FindPackageShare(pkg), *rest])."""
    assert type(sub).__name__ == "PathJoinSubstitution"
    first, *rest = sub.args[0]
    assert type(first).__name__ == "FindPackageShare" and first.args == ("clothgrasp_ros",)
    return "/".join(rest)


def test_nodes_are_this_packages_executables_with_its_params(description, monkeypatch):
    (entities,) = description.args
    nodes = _of(entities, "Node")
    params = yaml.safe_load((ROOT / "config" / "clothgrasp.yaml").read_text())
    scripts = _console_scripts(monkeypatch)
    assert [n.kwargs["executable"] for n in nodes] == [
        "replay_node",
        "keypart_node",
        "wrinkle_node",
        "grasp_node",
    ]
    assert [n.kwargs["name"] for n in nodes] == list(N.NODE_NAMES)
    for n in nodes:
        kw = n.kwargs
        assert kw["package"] == "clothgrasp_ros"
        assert kw["executable"] in scripts
        assert kw["name"] in params, f"no section {kw['name']} in config/clothgrasp.yaml"
        # every literal parameter the launch file sets is one the node declares in the YAML
        declared = params[kw["name"]]["ros__parameters"]
        for extra in kw["parameters"][1:]:
            assert set(extra) <= set(declared), (kw["name"], set(extra) - set(declared))
        # the camera topic remapped is the nodes' default cloud_topic
        for src, _ in kw.get("remappings", []):
            assert src == declared["cloud_topic"]
    assert "remappings" not in nodes[3].kwargs  # grasp_node does not read the cloud


def test_replay_node_only_with_a_path(description):
    (entities,) = description.args
    replay = _of(entities, "Node")[0]
    cond = replay.kwargs["condition"]
    assert type(cond).__name__ == "LaunchConfigurationNotEquals" and cond.args == (
        "replay_path",
        "",
    )
    assert all("condition" not in n.kwargs for n in _of(entities, "Node")[1:])


def test_arguments_default_to_installed_files(description):
    (entities,) = description.args
    args = {a.args[0]: a.kwargs["default_value"] for a in _of(entities, "DeclareLaunchArgument")}
    assert set(args) == {
        "params_file",
        "cloud_topic",
        "namespace",
        "debug",
        "replay_path",
        "rate_hz",
        "fastdds_profile",
    }
    # the files the defaults point at exist in the source tree and setup.py
    # installs them (share/<pkg>/config)
    rel = _substituted_path(args["params_file"])
    assert (ROOT / rel).is_file(), rel
    assert (
        args["fastdds_profile"] == ""
    )  # no profile unless asked for: none is needed for correctness
    assert (
        ROOT / "config" / "fastdds_large_messages.xml"
    ).is_file()  # the one the description names
    setup = (ROOT / "setup.py").read_text()
    assert '"/config", glob("config/*.yaml") + glob("config/*.xml")' in setup
    assert '"/launch", glob("launch/*.launch.py")' in setup
    # both Fast DDS variables, set only when a profile is given
    env = _of(entities, "SetEnvironmentVariable")
    assert sorted(e.args[0] for e in env) == [
        "FASTDDS_DEFAULT_PROFILES_FILE",
        "FASTRTPS_DEFAULT_PROFILES_FILE",
    ]
    assert all(e.kwargs["condition"].args == ("fastdds_profile", "") for e in env)
    # the environment comes before the nodes that read it
    kinds = [type(e).__name__ for e in entities]
    assert max(i for i, k in enumerate(kinds) if k == "SetEnvironmentVariable") < kinds.index(
        "Node"
    )


def test_setup_ships_every_file_the_package_reads_at_run_time(monkeypatch):
    """The bundled models and the labelling page's files are in the packages and their data
    (a folder Python could import but ``packages`` left out made setuptools warn, and a later
    setuptools drops it)."""
    kw = _setup_kwargs(monkeypatch)
    packages = set(kw["packages"])
    data = kw["package_data"]
    assert "tests_require" not in kw  # unknown to setuptools: a warning on every install
    shipped = []
    for folder in (
        ROOT / "clothgrasp_ros" / "annotate" / "static",
        ROOT / "clothgrasp_ros" / "data",
    ):
        for f in sorted(folder.iterdir()):
            if f.suffix in (".py", ".md") or f.name == "__pycache__":
                continue
            rel = f.relative_to(ROOT)
            # a pattern of a package the file lies under, relative to that package's folder
            owners = [p for p in packages if rel.as_posix().startswith(p.replace(".", "/") + "/")]
            assert any(
                fnmatch.fnmatch(rel.relative_to(p.replace(".", "/")).as_posix(), pat)
                for p in owners
                for pat in data.get(p, [])
            ), rel
            shipped.append(rel.as_posix())
    assert "clothgrasp_ros/annotate/static/index.html" in shipped
    assert "clothgrasp_ros/data/keypart_net.onnx" in shipped
