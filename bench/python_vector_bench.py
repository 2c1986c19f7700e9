"""Moves executed per second by one Env and by VectorEnv(2), side by side in one run, images off and
on (figures in docs/RESULTS.md). Each environment executes the gold move of a board drawn from the dev
split, then draws the next (Env: reset(); VectorEnv: its autoreset step), so both time the same
work: the move in physics, the observation, the next board.

    PYTHONPATH=build/python /usr/bin/python3 bench/python_vector_bench.py [--moves N] [--repeats R] [--json FILE]
"""
import argparse
import json
import statistics
import time

import numpy as np

import advice_blocks as ab

p = argparse.ArgumentParser()
p.add_argument("--moves", type=int, default=60, help="moves per environment and repeat")
p.add_argument("--repeats", type=int, default=3)
p.add_argument("--json")
args = p.parse_args()
corpus = ab.Corpus()
dev = corpus.split("dev")
results = {"cpu": open("/proc/cpuinfo").read().split("model name")[1].split("\n")[0].strip(": "), "moves": args.moves}


def gold_of(env):
    g = env.gold()
    return {"source": g["source"], "target": g["target"]}


def one_env(images):
    env = ab.Env(corpus=corpus, split="dev", images=images, image_size=128)
    env.reset(seed=1)
    t = time.perf_counter()
    for _ in range(args.moves):
        env.step(gold_of(env))
        env.reset()
    return args.moves / (time.perf_counter() - t)


def vector_env(images, n=2):
    envs = ab.VectorEnv(n, corpus=corpus, split="dev", images=images, image_size=128)
    envs.reset(seed=1)
    t = time.perf_counter()
    for _ in range(args.moves):
        actions = [gold_of(e) for e in envs.envs]
        envs.step({k: np.stack([a[k] for a in actions]) for k in ("source", "target")})  # the moves
        envs.step(envs.action_space.sample())  # the autoreset: every environment reset at once
    rate = n * args.moves / (time.perf_counter() - t)
    envs.close()
    return rate


for images in (False, True):
    key = "images" if images else "no_images"
    singles, vectors = [], []
    for _ in range(args.repeats):  # interleaved, so that both see the same machine
        singles.append(one_env(images))
        vectors.append(vector_env(images))
    results[key] = {"env_moves_per_s": statistics.median(singles), "vector2_moves_per_s": statistics.median(vectors),
                    "speedup": statistics.median(vectors) / statistics.median(singles),
                    "env_runs": singles, "vector2_runs": vectors}
    print(f"{key}: Env {results[key]['env_moves_per_s']:.1f} moves/s, VectorEnv(2) {results[key]['vector2_moves_per_s']:.1f} "
          f"moves/s, x{results[key]['speedup']:.2f}")
if args.json:
    with open(args.json, "w") as f:
        json.dump(results, f, indent=2)
