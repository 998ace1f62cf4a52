"""The net itself, in torch (training only): a thin three-level U-Net, its ONNX export.

Widths ``(w0, w1, w2, w3)``: two 3 x 3 convolutions with ReLU at each level
(w0 at full resolution, w1 at 1/2, w2 at 1/4, w3 at 1/8, those dilated 2
and 4 for context), max pooling down,
bilinear upsampling and concatenation with the level's features up, a 1 x 1
convolution to the class scores.  With ``garment_head``, a second output:
the garment's class (:data:`.channels.GARMENTS`: a textile, a shirt, a
t-shirt or pants) from the 1/8 level's features averaged and maximised over
the whole input, one linear layer (what a neck is depends on the whole
garment, sleeves or legs, and a textile is a textile everywhere).  With
``members`` > 1, that many such nets side by side, their outputs the
logarithm of their probabilities' mean (an ensemble of nets trained with
different seeds, :mod:`.ensemble`; the softmax of its output is that mean).  Each 3 x 3 convolution is followed by
batch normalisation, which the ONNX export folds into it
(:func:`load_onnx_weights` reads the folded weights back to fine-tune a net).  Three levels: the
120 rows of a 160 x 120 input divide by 8.

``w0 = 0``: no full-resolution level.  The input's 2 x 2 pixel blocks are
rearranged into 4 x its channels at 1/2 resolution (space to depth, no
information lost), the U-Net starts there, and its 1 x 1 head gives 4 x the
class scores that are rearranged back to full resolution (depth to space,
the sub-pixel convolution of Shi et al. 2016).  It skips the two levels
that do the least per multiply-add in ``cv2.dnn`` (8 channels over every
pixel) and still answers at the input's resolution: half the bundled
architecture's forward pass, better on the synthetic tuning scenes, but it
loses real collars that the bundled net finds, so it is an option, not the
bundled net (docs/accuracy.md, "No full-resolution level").
"""

from __future__ import annotations

import io
import warnings
from typing import Sequence

import numpy as np

__all__ = ["DEFAULT_WIDTHS", "build_unet", "export_onnx", "load_onnx_weights"]

DEFAULT_WIDTHS = (8, 16, 32, 64)
#: Dilations of the two convolutions at 1/8 resolution: the whole garment in view of each
#: pixel (which key part a neck is depends on the garment around it).
DEFAULT_MID_DILATION = (2, 4)


def build_unet(
    in_channels: int,
    n_classes: int,
    widths: Sequence[int] = DEFAULT_WIDTHS,
    mid_dilation: Sequence[int] = DEFAULT_MID_DILATION,
    garment_head: int = 0,
    members: int = 1,
):
    """A torch ``nn.Module``: (N, in_channels, h, w) float32 -> (N, n_classes, h, w) scores.

    ``h`` and ``w`` must be multiples of 8; ``mid_dilation``: of the two convolutions at 1/8;
    ``widths[0]`` 0: no full-resolution level (space to depth, the module docstring).
    ``garment_head`` > 0: the module returns ``(scores, garment)``, ``garment`` (N,
    garment_head) scores of the whole input's garment class.  ``members`` > 1: an
    ensemble of that many (see the module docstring).
    """
    # torch: the learn extra, training only (not on the inference path)
    import torch
    from torch import nn

    def block(a, b, d=(1, 1)):
        return nn.Sequential(
            nn.Conv2d(a, b, 3, padding=d[0], dilation=d[0], bias=False), nn.BatchNorm2d(b),
            nn.ReLU(inplace=True),
            nn.Conv2d(b, b, 3, padding=d[1], dilation=d[1], bias=False), nn.BatchNorm2d(b),
            nn.ReLU(inplace=True),
        )  # fmt: skip

    if int(members) > 1:
        return _Ensemble(
            [build_unet(in_channels, n_classes, widths, mid_dilation, garment_head)
             for _ in range(int(members))]
        )  # fmt: skip
    w0, w1, w2, w3 = (int(v) for v in widths)
    if w0 < 0 or min(w1, w2, w3) < 1:
        raise ValueError(f"widths must be W0 >= 0 and W1, W2, W3 >= 1, got {list(widths)}")
    full = w0 > 0  # else no full-resolution level: space to depth (the module docstring)

    class UNet(nn.Module):
        def __init__(self):
            super().__init__()
            # in the graph's order of convolutions (load_onnx_weights reads them so)
            if full:
                self.enc0 = block(in_channels, w0)
            self.enc1 = block(w0 if full else 4 * in_channels, w1)
            self.enc2, self.mid = block(w1, w2), block(w2, w3, tuple(int(v) for v in mid_dilation))
            self.dec2, self.dec1 = block(w3 + w2, w2), block(w2 + w1, w1)
            if full:
                self.dec0 = block(w1 + w0, w0)
            self.head = nn.Conv2d(w0, n_classes, 1) if full else nn.Conv2d(w1, 4 * n_classes, 1)
            # the 1/8 features' mean and maximum over the input, to the garment's class
            self.garment = nn.Linear(2 * w3, int(garment_head)) if garment_head else None
            self.has_garment_head = bool(garment_head)
            self.pool = nn.MaxPool2d(2)
            self.up = nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False)

        def forward(self, x):
            if full:
                e0 = self.enc0(x)
                e1 = self.enc1(self.pool(e0))
            else:
                e1 = self.enc1(nn.functional.pixel_unshuffle(x, 2))
            e2 = self.enc2(self.pool(e1))
            m = self.mid(self.pool(e2))
            d2 = self.dec2(torch.cat([self.up(m), e2], 1))
            d1 = self.dec1(torch.cat([self.up(d2), e1], 1))
            if full:
                d0 = self.dec0(torch.cat([self.up(d1), e0], 1))
            pooled = None
            if self.garment is not None:  # (before the head: the bundled graph's node order)
                pooled = torch.cat([m.mean(dim=(2, 3)), m.amax(dim=(2, 3))], 1)
            if full:
                scores = self.head(d0)
            else:
                scores = nn.functional.pixel_shuffle(self.head(d1), 2)
            return scores if pooled is None else (scores, self.garment(pooled))

    return UNet()


def _Ensemble(nets):
    """The ensemble module of :func:`build_unet` (torch imported only when one is built)."""
    # torch: the learn extra, training only (not on the inference path)
    import torch
    from torch import nn

    class Ensemble(nn.Module):
        def __init__(self):
            super().__init__()
            self.members = nn.ModuleList(nets)
            self.has_garment_head = nets[0].has_garment_head

        def forward(self, x):
            outs = [m(x) for m in self.members]
            if not self.has_garment_head:
                return torch.log(sum(torch.softmax(o, 1) for o in outs) / len(outs))
            # log of the mean probability: a softmax of it (the detector's) is that mean
            return tuple(
                torch.log(sum(torch.softmax(o[k], 1) for o in outs) / len(outs)) for k in (0, 1)
            )

    return Ensemble()


def export_onnx(model, in_channels: int, resolution) -> bytes:
    """The serialized ONNX model (opset 17, weights embedded) of a torch net.

    ``resolution``: (width, height) of its input.  Outputs ``scores``, and
    ``garment`` for a net with a garment head.  The TorchScript exporter
    (``dynamo=False``): the dynamo exporter's graphs break ``cv2.dnn``.
    """
    # torch: the learn extra, training only (not on the inference path)
    import torch

    model = model.eval()
    x = torch.zeros(1, in_channels, resolution[1], resolution[0])
    buf = io.BytesIO()
    with warnings.catch_warnings():  # the TorchScript exporter's deprecation, on purpose
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            model,
            (x,),
            buf,
            dynamo=False,
            opset_version=17,
            input_names=["channels"],
            output_names=["scores"]
            + (["garment"] if getattr(model, "has_garment_head", False) else []),
            do_constant_folding=True,
        )
    return buf.getvalue()


def load_onnx_weights(model, data: bytes) -> None:
    """Set a torch net's weights from its ONNX export, to fine-tune it.

    The export folds each batch normalisation into the convolution before it,
    so each convolution (in graph order, the net's order) gets the folded
    weights and bias, and its batch normalisation becomes the identity plus
    that bias (mean 0, variance 1 - eps, scale 1): in eval mode the net is
    the exported one, which is how :func:`.training.train_net` fine-tunes it
    (batch normalisation frozen).  A garment head's linear layer is the graph's
    ``Gemm``.

    Raises
    ------
    ValueError
        The ONNX graph has another number of convolutions or other shapes, or a
        garment head where the net has none (or none where it has one).
    """
    # onnx and torch: the learn extra, training only
    import onnx
    import torch
    from onnx import numpy_helper
    from torch import nn

    graph = onnx.load_from_string(data).graph
    inits = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    # the exporter keeps one copy of equal initializers (an untrained net's zero biases) and
    # feeds the others through Identity nodes
    for node in graph.node:
        if node.op_type == "Identity" and node.input[0] in inits:
            inits[node.output[0]] = inits[node.input[0]]
    onnx_convs = [n for n in graph.node if n.op_type == "Conv"]
    onnx_gemms = [n for n in graph.node if n.op_type == "Gemm"]
    layers = list(model.modules())
    convs = [(i, m) for i, m in enumerate(layers) if isinstance(m, nn.Conv2d)]
    if len(onnx_convs) != len(convs):
        raise ValueError(f"the base net has {len(onnx_convs)} convolutions, this net {len(convs)}")
    heads = [m for m in layers if isinstance(m, nn.Linear)]  # the garment heads, in order
    if len(onnx_gemms) != len(heads):
        raise ValueError(
            f"the base net has {len(onnx_gemms) or 'no'} garment head(s), this net "
            f"{len(heads) or 'none'}"
        )
    with torch.no_grad():
        for node, (i, conv) in zip(onnx_convs, convs):
            w = np.asarray(inits[node.input[1]])
            b = np.asarray(inits[node.input[2]]) if len(node.input) > 2 else None
            if tuple(w.shape) != tuple(conv.weight.shape):
                raise ValueError(
                    f"the base net's convolution {node.name!r} has weights {w.shape}, "
                    f"this net {tuple(conv.weight.shape)}"
                )
            conv.weight.copy_(torch.from_numpy(w.copy()))
            bn = layers[i + 1] if i + 1 < len(layers) else None
            bias = torch.from_numpy(b.copy()) if b is not None else torch.zeros(w.shape[0])
            if isinstance(bn, nn.BatchNorm2d):
                bn.weight.fill_(1.0)
                bn.bias.copy_(bias)
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
            else:
                conv.bias.copy_(bias)
        for node, head in zip(onnx_gemms, heads):  # (out, in) weights (transB), the bias
            w, b = (np.asarray(inits[node.input[k]]) for k in (1, 2))
            if tuple(w.shape) != tuple(head.weight.shape):
                raise ValueError(
                    f"the base net's garment head has weights {w.shape}, this net "
                    f"{tuple(head.weight.shape)}"
                )
            head.weight.copy_(torch.from_numpy(w.copy()))
            head.bias.copy_(torch.from_numpy(b.copy()))
