#!/usr/bin/env python3
"""A controller process in Python for the Zero-One testbed: runs a policy bundle's network
in numpy float64 and keeps the contract of schedules/IPC.md through iceoryx2's Python
bindings. Start it from zo, which gives it the session and the widths:

    zo replay --schedule s.json --policy builtin \\
        --controller-cmd 'python3 examples/controllers/python/zo_controller.py'

Without --policy it runs the bundle zo was given (ZO_POLICY). The arithmetic is the one of
zo's f64 evaluator (controller/src/bundle/eval.rs), transcribed operation for operation (a
dot product in eight lanes reduced pairwise, tanh from the same bounded exp), so an ideal
replay driven by this controller gives the offline total bit for bit. Bundles with an LSTM
are refused (this example runs dense chains only).

Options for trying the loop's supervision: --work-us N spends N µs of CPU per action (a
slow controller), --contract-version V says hello with another version.
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import onnx
from onnx import numpy_helper

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import zo_contract  # noqa: E402

LOG2_E = 1.4426950408889634
LN2_HI = 6.9314718036912382e-01
LN2_LO = 1.9082149292705877e-10
SHIFT = 6755399441055744.0
INV_FACT = [1.0 / math.factorial(k) for k in range(14)]
SHIFT_BITS = np.float64(SHIFT).view(np.uint64)


def exp_bounded(y):
    """e^y for y in [0, 40], exactly as eval.rs's exp_bounded (no fused multiply-adds)."""
    k = y * LOG2_E + SHIFT
    n = k - SHIFT
    r = (y - n * LN2_HI) - n * LN2_LO
    p = np.full_like(y, INV_FACT[13])
    for c in reversed(INV_FACT[:13]):
        p = p * r + c
    two_n = ((k.view(np.uint64) - SHIFT_BITS + np.uint64(1023)) << np.uint64(52)).view(np.float64)
    return p * two_n


def tanh(x):
    a = np.abs(x)
    t = exp_bounded(2.0 * np.where(a > 20.0, 20.0, a))
    return np.copysign((t - 1.0) / (t + 1.0), x)


def dense(w, b, x):
    """W x + b with eval.rs's summation order: eight lane accumulators over x's first
    8·⌊n/8⌋ entries, reduced ((a0+a1)+(a2+a3))+((a4+a5)+(a6+a7)), then the tail in order."""
    n = x.shape[0]
    chunks = n // 8
    acc = np.zeros((w.shape[0], 8))
    for c in range(chunks):
        acc = acc + w[:, 8 * c:8 * c + 8] * x[8 * c:8 * c + 8]
    s = ((acc[:, 0] + acc[:, 1]) + (acc[:, 2] + acc[:, 3])) + ((acc[:, 4] + acc[:, 5]) + (acc[:, 6] + acc[:, 7]))
    for k in range(8 * chunks, n):
        s = s + w[:, k] * x[k]
    return b + s


ACTIVATIONS = {
    "Tanh": tanh,
    "Relu": lambda v: np.maximum(v, 0.0),
    "Sigmoid": lambda v: np.array([1.0 / (1.0 + math.exp(-e)) for e in v]),
}


class Policy:
    """A bundle's dense chain (Concat pad → Gemm/activation …) and its action bounds."""

    def __init__(self, path):
        model = onnx.load(path)
        meta = {p.key: p.value for p in model.metadata_props}
        if meta.get("zo.role") != "victim":
            raise SystemExit(f"{path}: not a victim bundle (zo.role = {meta.get('zo.role')})")
        init = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
        self.pad = np.zeros(0)
        self.layers = []
        for node in model.graph.node:
            if node.op_type == "Concat":
                self.pad = init[node.input[1]].astype(np.float64).ravel()
            elif node.op_type == "Gemm":
                w, b = init[node.input[1]], init[node.input[2]]
                self.layers.append([w.astype(np.float64), b.astype(np.float64), None])
            elif node.op_type in ACTIVATIONS:
                self.layers[-1][2] = ACTIVATIONS[node.op_type]
            else:
                raise SystemExit(f"{path}: node {node.op_type}: this example runs dense chains only")
        self.low = np.array(json.loads(meta["zo.action_low"]))
        self.high = np.array(json.loads(meta["zo.action_high"]))

    def act(self, z):
        x = np.concatenate([np.asarray(z, dtype=np.float64), self.pad])
        for w, b, activation in self.layers:
            x = dense(w, b, x)
            if activation is not None:
                x = activation(x)
        # Rust's f64::clamp: max with the low bound, then min with the high one.
        return np.minimum(np.maximum(x, self.low), self.high)


def spin(us):
    end = time.perf_counter_ns() + int(us * 1e3)
    while time.perf_counter_ns() < end:
        pass


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", help="the victim bundle (default: ZO_POLICY, the one zo was given)")
    parser.add_argument("--work-us", type=float, default=0.0, help="extra CPU work per action (µs)")
    parser.add_argument("--contract-version", type=int, default=zo_contract.CONTRACT_VERSION,
                        help="the version the hello claims (to see a mismatch refused)")
    parser.add_argument("--no-tune", action="store_true",
                        help="leave this thread's scheduling as it is (no SCHED_FIFO 50, no 1 ns timer slack)")
    args = parser.parse_args()
    try:
        policy = Policy(args.policy or os.environ["ZO_POLICY"])
        link = zo_contract.ControllerLink(contract_version=args.contract_version, tune=not args.no_tune)
        if policy.low.shape[0] != link.act_width:
            raise SystemExit(f"the bundle's actions are {policy.low.shape[0]} wide, the plant's {link.act_width}")
        while (received := link.next()) is not None:
            seq, z, release_ns, arrived_ns = received
            action = policy.act(z)
            if args.work_us > 0:
                spin(args.work_us)
            link.send(seq, action.tolist(), release_ns, arrived_ns)
    except zo_contract.ContractError as e:
        print(f"zo_controller.py: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
