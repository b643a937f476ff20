"""Runs pycma's separable CMA-ES on the benchmark functions, as the reference for ours.

Usage: cma_reference.py CASES.json OUT.json
CASES.json: {"functions": ["sphere", ...], "dim": 120, "budget": 1500, "sigma": 0.5, "seeds": [1, ...]}
OUT.json:   {"cma": "4.5.0", "best": {"sphere": [best value per seed], ...}}

The same functions as zoopt_reference.py (minimum 0 at x = 0.2 in every coordinate), from
x0 = 0 with σ0 = `sigma`, bounds [-1, 1], the default population, and `CMA_diagonal=True`
(the separable algorithm for every iteration), for exactly `budget` evaluations.
"""
import json
import sys
from importlib.metadata import version

import cma
import numpy as np

from zoopt_reference import FUNCTIONS


def run(f, dim, budget, sigma, seed):
    options = {
        "bounds": [-1.0, 1.0],
        "CMA_diagonal": True,
        "seed": seed,
        "verbose": -9,
        "maxfevals": budget,
        "tolfun": 0,
        "tolx": 0,
        "tolfunhist": 0,
        "tolstagnation": 10**9,
        "tolflatfitness": 10**9,
    }
    es = cma.CMAEvolutionStrategy(np.zeros(dim), sigma, options)
    best, evaluated = float("inf"), 0
    while evaluated < budget:
        xs = es.ask()
        xs = xs[: budget - evaluated]
        values = [f(np.clip(x, -1.0, 1.0)) for x in xs]
        evaluated += len(xs)
        best = min(best, min(values))
        if len(xs) < es.popsize:
            break
        es.tell(xs, values)
    return best


def main():
    cases = json.load(open(sys.argv[1]))
    dim, budget, sigma = cases["dim"], cases["budget"], cases["sigma"]
    best = {name: [run(FUNCTIONS[name], dim, budget, sigma, seed) for seed in cases["seeds"]] for name in cases["functions"]}
    json.dump({"cma": version("cma"), "best": best}, open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
