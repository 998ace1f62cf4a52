"""Fixtures shared by test_nodes.py and test_graph_processes.py (imported there by name)."""

import numpy as np
import pytest

from clothgrasp_ros.perception import labels as L


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory):
    """Four synthetic samples (seed 3) written by the generator."""
    from clothgrasp_ros.synth import generate_dataset

    out = tmp_path_factory.mktemp("synth")
    generate_dataset(out, count=4, seed=3)
    return out


@pytest.fixture(scope="session")
def model_path(synth_dir, tmp_path_factory):
    """A key-part model that recognises a key part in every frame.

    The descriptors of the annotated key parts of three of the samples only
    (no ``none`` class) with k = 1: the tests check that the graph gives the
    detector's answer, so they need an answer with two grasp points, not an
    accurate model.
    """
    from clothgrasp_ros.io.dataset import iter_dataset
    from clothgrasp_ros.perception.keypart.paper.classifier import KeypartClassifier
    from clothgrasp_ros.perception.keypart.paper.training import train_model

    _, X, y = train_model(list(iter_dataset(synth_dir))[:3])
    y = np.asarray(y)
    keep = y != L.NONE
    model = KeypartClassifier(k=1)
    model.fit(X[keep], list(y[keep]))
    path = tmp_path_factory.mktemp("model") / "positives.npz"
    model.save(path)
    return str(path)


#: The paper's chain: the detector of the model_path fixture's k-NN model (the default
#: detector is the learned net).
PAPER = {"keypart_detector": "paper"}


def paper_parameters(model_path):
    """keypart_node's parameters for the :func:`model_path` model: the paper's detector, that
    model (a list of ``rclpy.parameter.Parameter``)."""
    from rclpy.parameter import Parameter

    return [
        Parameter("keypart_detector", value="paper"),
        Parameter("model_path", value=model_path),
    ]


def write_paper_yaml(folder) -> str:
    """config/clothgrasp.yaml with ``keypart_detector: paper`` (for the model_path model),
    written into ``folder``; its path."""
    import pathlib

    text = (pathlib.Path(__file__).resolve().parents[1] / "config" / "clothgrasp.yaml").read_text()
    if "    keypart_detector: net\n" not in text:
        raise ValueError("config/clothgrasp.yaml: no 'keypart_detector: net' line to change")
    path = pathlib.Path(folder) / "clothgrasp_paper.yaml"
    path.write_text(text.replace("    keypart_detector: net\n", "    keypart_detector: paper\n"))
    return str(path)


@pytest.fixture(scope="session")
def paper_yaml(tmp_path_factory):
    """:func:`write_paper_yaml` once a session."""
    return write_paper_yaml(tmp_path_factory.mktemp("params"))
