#!/usr/bin/env python3
"""Builds small fixed-weight ONNX surface models for the segmentation tests (no training).

Each model follows sclera's segmentation-model contract (geometry/oct/segmentation.h): input
"bscan" N x 1 x H x W float in [0, 1], output "surfaces" N x L x H x W, channel c = probability
that surface c passes through row h of column w. A model is one vertical convolution per channel
that measures the step of intensity across the row (mean of the `half` rows below minus the mean
of the `half` rows above, the row itself left out, so that an edge between two rows gives both the
same response), then a sigmoid: p = 1 / (1 + exp(-gain * (sign * step - threshold))).

usage: make_onnx_model.py OUT.onnx --half H --gain G --threshold T --channel +1 [--channel -1 ...]
  --channel +1 is a dark-to-bright surface, -1 a bright-to-dark one, in output channel order.
"""
import argparse

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


def build(half, gain, threshold, signs):
    channels = len(signs)
    size = 2 * half + 1
    weight = np.zeros((channels, 1, size, 1), dtype=np.float32)
    for c, sign in enumerate(signs):
        weight[c, 0, :half, 0] = -sign / half  # rows above
        weight[c, 0, half + 1:, 0] = sign / half  # rows below
    weight *= gain
    bias = np.full((channels,), -gain * threshold, dtype=np.float32)
    nodes = [
        helper.make_node("Conv", ["bscan", "w", "b"], ["step"], kernel_shape=[size, 1],
                         pads=[half, 0, half, 0]),
        helper.make_node("Sigmoid", ["step"], ["surfaces"]),
    ]
    graph = helper.make_graph(
        nodes, "sclera_test_surfaces",
        [helper.make_tensor_value_info("bscan", TensorProto.FLOAT, ["N", 1, "H", "W"])],
        [helper.make_tensor_value_info("surfaces", TensorProto.FLOAT, ["N", channels, "H", "W"])],
        [numpy_helper.from_array(weight, "w"), numpy_helper.from_array(bias, "b")])
    model = helper.make_model(graph, producer_name="sclera-tests",
                              opset_imports=[helper.make_opsetid("", 11)])
    model.ir_version = 6
    onnx.checker.check_model(model)
    return model


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("--half", type=int, default=3)
    parser.add_argument("--gain", type=float, default=20.0)
    parser.add_argument("--threshold", type=float, default=0.25)
    parser.add_argument("--channel", type=int, action="append", choices=[-1, 1], required=True)
    args = parser.parse_args()
    onnx.save(build(args.half, args.gain, args.threshold, args.channel), args.out)


if __name__ == "__main__":
    main()
