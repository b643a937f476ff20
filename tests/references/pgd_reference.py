#!/usr/bin/env python3
"""AdverTorch's L-infinity PGD with its default cross-entropy loss, in numpy (float64).

The paper's code ran `advertorch.attacks.PGDAttack(predict, eps, nb_iter, eps_iter,
clip_min=-1000, clip_max=1000)`: untargeted, loss `CrossEntropyLoss(reduction="sum")` on
the network's action means with the target action as the soft label. This script is that
loop (advertorch/attacks/iterative_projected_gradient.py, `perturb_iterative` with
ord=inf), written from AdverTorch's source, with the network's forward and backward
passes in numpy. The test compares zo's `--pgd ce` against it. A test tool: the product
never runs Python.

Input (JSON file): {"layers": [{"weight": [[...], ...] (out x in), "bias": [...],
                                "activation": "tanh" | "relu" | "sigmoid" | "identity"}],
                    "pad": [...] (constant inputs appended after z),
                    "cases": [{"z": [...], "target": [...], "eps": e, "eps_iter": s,
                               "nb_iter": n, "delta_init": [...] (optional, else zeros)}]}
Output (JSON file): {"deltas": [[...], ...]}
"""
import json
import sys

import numpy as np

ACT = {
    "identity": (lambda y: y, lambda y: np.ones_like(y)),
    "tanh": (np.tanh, lambda y: 1.0 - y * y),
    "relu": (lambda y: np.maximum(y, 0.0), lambda y: (y > 0.0).astype(np.float64)),
    "sigmoid": (lambda y: 1.0 / (1.0 + np.exp(-y)), lambda y: y * (1.0 - y)),
}


def forward(layers, x):
    """Outputs, keeping each layer's activated output for the backward pass."""
    cache = []
    for layer in layers:
        f, _ = ACT[layer["activation"]]
        y = f(layer["w"] @ x + layer["b"])
        cache.append((x, y))
        x = y
    return x, cache


def backward(layers, cache, d_out):
    """d loss / d input for the forward pass that filled `cache`."""
    d = d_out
    for layer, (_, y) in zip(reversed(layers), reversed(cache)):
        _, df = ACT[layer["activation"]]
        d = layer["w"].T @ (d * df(y))
    return d


def cross_entropy_sum(logits, target):
    """torch.nn.CrossEntropyLoss(reduction="sum") with class-probability targets, and its
    gradient with respect to the logits."""
    shifted = logits - logits.max()
    log_softmax = shifted - np.log(np.exp(shifted).sum())
    loss = -(target * log_softmax).sum()
    grad = np.exp(log_softmax) * target.sum() - target
    return loss, grad


def pgd(layers, pad, case):
    x = np.array(case["z"], dtype=np.float64)
    y = np.array(case["target"], dtype=np.float64)
    eps, eps_iter = case["eps"], case["eps_iter"]
    delta = np.array(case.get("delta_init", np.zeros_like(x)), dtype=np.float64)
    for _ in range(case["nb_iter"]):
        inputs = np.concatenate([x + delta, pad])
        out, cache = forward(layers, inputs)
        _, d_out = cross_entropy_sum(out, y)  # not minimize: the loss is ascended
        grad = backward(layers, cache, d_out)[: len(x)]
        delta = delta + eps_iter * np.sign(grad)
        delta = np.clip(delta, -eps, eps)
        delta = np.clip(x + delta, -1000.0, 1000.0) - x
    return delta


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: pgd_reference.py CASES.json OUT.json")
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    layers = [
        {"w": np.array(l["weight"], dtype=np.float64), "b": np.array(l["bias"], dtype=np.float64),
         "activation": l["activation"]}
        for l in spec["layers"]
    ]
    pad = np.array(spec["pad"], dtype=np.float64)
    deltas = [pgd(layers, pad, c).tolist() for c in spec["cases"]]
    with open(sys.argv[2], "w") as f:
        json.dump({"deltas": deltas}, f)


if __name__ == "__main__":
    main()
