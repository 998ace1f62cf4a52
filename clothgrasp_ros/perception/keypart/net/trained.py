"""A trained net as ``clothgrasp train`` saves it: its ONNX file, history and summary."""

from __future__ import annotations

from typing import List

from .model import NetModel

__all__ = ["TrainedNet"]


class TrainedNet:
    """A net trained by :func:`train_net`: what ``clothgrasp train`` saves.

    Attributes
    ----------
    model : NetModel
        The net (what ``NetDetector.from_config`` accepts).
    data : bytes
        Its ONNX file.
    history : list of dict
        Per epoch: ``epoch``, ``loss``, ``val_loss``, ``val_iou``, ``val_answers`` (and
        ``val_garments`` for a net with a garment head).
    n_train, n_val : int
    """

    def __init__(self, data: bytes, history: List[dict], n_train: int, n_val: int):
        self.data = data
        self.model = NetModel(data, "<trained net>")
        self.history, self.n_train, self.n_val = history, n_train, n_val

    def save(self, path) -> None:
        """Write the ONNX file."""
        with open(path, "wb") as fh:
            fh.write(self.data)

    def summary(self) -> str:
        """The last epoch's figures, a few lines."""
        last = self.history[-1] if self.history else {}
        members = int(self.model.meta.get("arch", {}).get("members", 1))
        what = f"{members} nets (their mean)" if members > 1 else f"{len(self.history)} epochs"
        lines = [
            f"net trained on {self.n_train} samples, {self.n_val} held out, "
            f"{what}, {len(self.data) / 1024:.0f} KB",
        ]
        if last:
            lines.append(
                f"last epoch: loss {last['loss']:.4f}, validation loss {last['val_loss']:.4f}, "
                f"key-part IoU {last['val_iou']:.3f}, answers right {last['val_answers']:.3f}"
                + (
                    f", garments right {last['val_garments']:.3f}"
                    if "val_garments" in last
                    else ""
                )
            )
        return "\n".join(lines)
