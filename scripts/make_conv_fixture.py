#!/usr/bin/env python3
"""PyTorch's outputs and gradients of single convolution layers, the fixture that
`shared::conv` is tested against (shared/tests/conv_torch.rs).

Usage (torch is not in the test venv; any python with torch and numpy):
    python3 -m venv /tmp/torch-venv && /tmp/torch-venv/bin/pip install torch numpy
    /tmp/torch-venv/bin/python scripts/make_conv_fixture.py tests/fixtures/conv_torch
(the committed fixture: torch 2.16.0 from PyPI, CPU, one thread)

Writes PREFIX.json (the cases: shapes, stride, batch, where each array lies) and
PREFIX.bin (every array, float32 little-endian, one after the other). Each case is a
`torch.nn.functional.conv2d` of the MinAtar DQN's layer (16 filters 3x3 stride 1 on
10x10x4, batch 1 and 32) or one of the Nature DQN's three (32 8x8/4 on 84x84x4, 64
4x4/2 on 20x20x32, 64 3x3/1 on 9x9x64, batch 1 and, for the first, 2), and the
gradients of the loss sum(out * upstream) with respect to the weight, the bias and
the input.

The weights, biases, inputs and upstream gradients are not stored: both sides make
them from the same formula (`value(i, salt)` below; `shared/tests/conv_torch.rs` has
its twin), in the project's own layout: images channels last (H x W x C, sample
after sample), W as (filters x patch) column-major with the patch in (dy, dx, c)
order, then b. Results are stored in that layout too; the permutes to and from
PyTorch's NCHW and OIHW are done here.
"""

import json
import sys

import numpy as np
import torch

CASES = [
    # name, [h, w, c], filters, kernel, stride, batch
    ("minatar-b1", [10, 10, 4], 16, 3, 1, 1),
    ("minatar-b32", [10, 10, 4], 16, 3, 1, 32),
    ("nature1-b1", [84, 84, 4], 32, 8, 4, 1),
    ("nature1-b2", [84, 84, 4], 32, 8, 4, 2),
    ("nature2-b1", [20, 20, 32], 64, 4, 2, 1),
    ("nature3-b1", [9, 9, 64], 64, 3, 1, 1),
]


def value(n, salt):
    """n values in [-1, 1) (and a scale), the same on both sides: a multiplicative hash
    of the index, exact in float64, then rounded to float32."""
    i = np.arange(n, dtype=np.uint64)
    h = (i * np.uint64(2654435761) + np.uint64(salt) * np.uint64(40503)) % np.uint64(2003)
    return (h.astype(np.float64) / 1001.5 - 1.0).astype(np.float32)


def case(name, shape, filters, kernel, stride, batch):
    h, w, c = shape
    patch = kernel * kernel * c
    scale = np.float32(1.0 / np.sqrt(patch))
    weight = value(filters * patch, 1) * scale  # ours: (filters x patch) column-major
    bias = value(filters, 2) * np.float32(0.1)
    x = value(batch * h * w * c, 3)  # ours: B x H x W x C
    # PyTorch's layouts: OIHW from our (patch x filters) row-major = column-major W.
    w_ours = weight.reshape(patch, filters).T  # [o, p], p = (dy * k + dx) * c + ci
    w_oihw = w_ours.reshape(filters, kernel, kernel, c).transpose(0, 3, 1, 2)
    x_nchw = x.reshape(batch, h, w, c).transpose(0, 3, 1, 2)
    tw = torch.tensor(np.ascontiguousarray(w_oihw), requires_grad=True)
    tb = torch.tensor(bias, requires_grad=True)
    tx = torch.tensor(np.ascontiguousarray(x_nchw), requires_grad=True)
    out = torch.nn.functional.conv2d(tx, tw, tb, stride=stride)
    oh, ow = out.shape[2], out.shape[3]
    upstream_ours = value(batch * oh * ow * filters, 4)  # B x H' x W' x filters
    upstream = torch.tensor(np.ascontiguousarray(upstream_ours.reshape(batch, oh, ow, filters).transpose(0, 3, 1, 2)))
    loss = (out * upstream).sum()
    loss.backward()
    to_hwc = lambda t: t.detach().numpy().transpose(0, 2, 3, 1).reshape(-1)  # noqa: E731
    d_w = tw.grad.numpy().transpose(0, 2, 3, 1).reshape(filters, patch).T.reshape(-1)
    arrays = {
        "out": to_hwc(out),
        "d_weight": d_w,
        "d_bias": tb.grad.numpy(),
        "d_input": to_hwc(tx.grad),
    }
    meta = {
        "name": name,
        "shape": shape,
        "filters": filters,
        "kernel": kernel,
        "stride": stride,
        "batch": batch,
        "output_shape": [int(oh), int(ow), filters],
        "loss": float(loss.detach()),
    }
    return meta, arrays


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: make_conv_fixture.py PREFIX (writes PREFIX.json and PREFIX.bin)")
    prefix = sys.argv[1]
    torch.set_num_threads(1)
    cases, blobs, offset = [], [], 0
    for spec in CASES:
        meta, arrays = case(*spec)
        meta["arrays"] = {}
        for key, a in arrays.items():
            a = np.ascontiguousarray(a, dtype="<f4")
            meta["arrays"][key] = [offset, int(a.size)]
            offset += int(a.size)
            blobs.append(a.tobytes())
        cases.append(meta)
    with open(prefix + ".bin", "wb") as f:
        f.write(b"".join(blobs))
    with open(prefix + ".json", "w") as f:
        json.dump({"torch": torch.__version__, "cases": cases}, f, indent=1)
        f.write("\n")
    print(f"{len(cases)} cases, {offset} floats, torch {torch.__version__}", file=sys.stderr)


if __name__ == "__main__":
    main()
