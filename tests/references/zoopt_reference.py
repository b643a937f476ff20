"""Runs ZOOpt's SRACOS on the benchmark functions, as the reference for our SRACOS.

Usage: zoopt_reference.py CASES.json OUT.json
CASES.json: {"functions": ["sphere", ...], "dim": 120, "budget": 1500, "seeds": [0, ...]}
OUT.json:   {"zoopt": "0.4.2", "best": {"sphere": [best value per seed], ...}}

The functions are shifted so the minimum (0) sits at x = 0.2 in every coordinate, inside
the search box [-1, 1]^dim, as in ZOOpt's own examples; tests/e2e/sracos_vs_zoopt.rs
defines the same functions in Rust.
"""
import contextlib
import io
import json
import sys
from importlib.metadata import version

import numpy as np
from zoopt import Dimension, Objective, Opt, Parameter

SHIFT = 0.2


def sphere(x):
    v = np.asarray(x) - SHIFT
    return float(np.sum(v * v))


def ackley(x):
    v = np.asarray(x) - SHIFT
    n = v.size
    return float(-20.0 * np.exp(-0.2 * np.sqrt(np.sum(v * v) / n)) - np.exp(np.sum(np.cos(2.0 * np.pi * v)) / n) + 20.0 + np.e)


def rastrigin(x):
    v = np.asarray(x) - SHIFT
    return float(10.0 * v.size + np.sum(v * v - 10.0 * np.cos(2.0 * np.pi * v)))


FUNCTIONS = {"sphere": sphere, "ackley": ackley, "rastrigin": rastrigin}


def main():
    cases = json.load(open(sys.argv[1]))
    dim, budget = cases["dim"], cases["budget"]
    best = {}
    for name in cases["functions"]:
        f = FUNCTIONS[name]
        values = []
        for seed in cases["seeds"]:
            objective = Objective(lambda s: f(s.get_x()), Dimension(dim, [[-1.0, 1.0]] * dim, [True] * dim))
            parameter = Parameter(budget=budget, seed=seed)
            with contextlib.redirect_stdout(io.StringIO()):  # ZOOpt prints its result
                solution = Opt.min(objective, parameter)
            values.append(solution.get_value())
        best[name] = values
    json.dump({"zoopt": version("zoopt"), "best": best}, open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
