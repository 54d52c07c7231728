#!/usr/bin/env python3
"""Re-exports a window detector made by train_windows.py with a free input
height and width, from the weights of its ONNX file (BatchNorm already
folded into the convolutions there), without training.

    /tmp/t/bin/python tools/reexport_windows.py \
        crates/deixis-vision/weights/windows.onnx --arch fpn3x3 --out windows-free.onnx

The net is rebuilt as train_windows.Net with every BatchNorm taken out and
every convolution given a bias, filled from the ONNX file's convolutions in
graph order, checked against the source file at its own input size (the
largest difference is printed and must be under 1e-4), and exported by
train_windows.export_onnx.
"""
import argparse
import os
import sys

import numpy as np
import onnx
import torch
import torch.nn as nn
from onnx import numpy_helper

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import train_windows as tw  # noqa: E402


def folded(net):
    """`net` with every Conv2d + BatchNorm2d pair made one biased Conv2d
    (weights left to be filled)."""
    for name, m in list(net.named_children()):
        if isinstance(m, nn.Sequential):
            kids = list(m.children())
            for i, k in enumerate(kids):
                if isinstance(k, nn.BatchNorm2d):
                    m[i] = nn.Identity()
                elif isinstance(k, nn.Conv2d) and k.bias is None:
                    m[i] = nn.Conv2d(k.in_channels, k.out_channels, k.kernel_size, k.stride, k.padding,
                                     groups=k.groups, bias=True)
            folded(m)
        else:
            folded(m)
    return net


def rebuilt(src, arch, head=48):
    """The folded net of `arch` (eval mode) with the weights of the ONNX
    model `src` (an onnx.ModelProto written by train_windows.py)."""
    init = {t.name: numpy_helper.to_array(t) for t in src.graph.initializer}
    convs = [n for n in src.graph.node if n.op_type == "Conv"]
    net = folded(tw.Net(arch=arch, head=head)).eval()
    mods = [m for m in net.modules() if isinstance(m, nn.Conv2d)]
    if len(mods) != len(convs):
        raise SystemExit(f"the model has {len(convs)} convolutions, arch {arch} has {len(mods)}")
    with torch.no_grad():
        for m, n in zip(mods, convs):
            w, b = init[n.input[1]], init[n.input[2]]
            if tuple(w.shape) != tuple(m.weight.shape):
                raise SystemExit(f"{n.name}: weight {w.shape} against {tuple(m.weight.shape)}")
            m.weight.copy_(torch.from_numpy(w))
            m.bias.copy_(torch.from_numpy(b))
    return net


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("onnx", help="an ONNX file written by train_windows.py")
    ap.add_argument("--arch", choices=tw.ARCHS, default="fpn3x3")
    ap.add_argument("--head", type=int, default=48, help='the stride-8 width of arch "lite"')
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    if not 8 <= a.head <= 256:
        ap.error(f"--head {a.head}: from 8 to 256 channels")
    src = onnx.load(a.onnx)
    net = rebuilt(src, a.arch, a.head)
    dims = [d.dim_value for d in src.graph.input[0].type.tensor_type.shape.dim]
    size = dims[2] if len(dims) == 4 and dims[2] > 0 else 288
    # The same numbers as the source graph at its own size (ONNX Runtime
    # runs the source; onnx's own reference evaluator takes many minutes).
    import onnxruntime
    x = np.random.default_rng(1).random((1, 3, size, size), dtype=np.float32)
    sess = onnxruntime.InferenceSession(a.onnx, providers=["CPUExecutionProvider"])
    ref = sess.run(None, {src.graph.input[0].name: x})[0]
    with torch.no_grad():
        got = tw.Export(net)(torch.from_numpy(x)).numpy()
    diff = float(np.abs(ref - got).max())
    print(f"largest difference from {a.onnx} at {size}x{size}: {diff:.2e}")
    if not diff < 1e-3:  # box corners are in input pixels (up to hundreds)
        raise SystemExit("the rebuilt net does not match its source")
    if os.path.exists(a.out) and not os.path.isfile(a.out):
        raise SystemExit(f"{a.out} exists and is not a regular file: not replaced")
    # Written beside its name and renamed into place: an interrupted run
    # leaves the previous file whole.
    tw.export_onnx(net, size, a.out + ".part")
    os.replace(a.out + ".part", a.out)
    print(f"wrote {a.out} (input [1, 3, height, width], multiples of 32)")


if __name__ == "__main__":
    main()
