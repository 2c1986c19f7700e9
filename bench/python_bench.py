"""Benchmarks of the Python package, side by side in one run (figures in docs/RESULTS.md):
  1. Env.step without images, steps per second, on one core;
  2. Models.predict_split("test") from Python against `blocks eval`'s own prediction time (same models, same run);
  3. image hand-over as an array (render included) against writing and reading a PNG of the same image;
     `blocks bench render` times the hand-over copy alone against the PNG round trip.

    PYTHONPATH=build/python /usr/bin/python3 bench/python_bench.py MODELS_DIR build/tools/blocks [--json FILE]
"""
import argparse
import json
import os
import re
import statistics
import sys
import subprocess
import tempfile
import time

import numpy as np

import advice_blocks as ab

p = argparse.ArgumentParser()
p.add_argument("models")
p.add_argument("blocks")
p.add_argument("--json")
p.add_argument("--repeats", type=int, default=5)
args = p.parse_args()
os.sched_setaffinity(0, {0})  # one core, for the Python side
corpus = ab.Corpus()
models = ab.Models.load(args.models)
test = corpus.split("test")
results = {"cpu": open("/proc/cpuinfo").read().split("model name")[1].split("\n")[0].strip(": "), "cores_used": 1}

# 1. Env.step, no images: our model's plans computed first, so only the episode is timed.
env = ab.Env(corpus=corpus, split="test")
plans = [models.predict(test.example(i)["board"], test.example(i)["instruction"]) for i in range(len(test))]
rates = []
for _ in range(args.repeats):
    t = 0.0
    for i, plan in enumerate(plans):
        env.reset(options={"index": i})
        t0 = time.perf_counter()
        env.step(plan)
        t += time.perf_counter() - t0
    rates.append(len(plans) / t)
results["env_step_per_s"] = {"median": statistics.median(rates), "min": min(rates), "max": max(rates), "steps": len(plans)}

# 2. predict_split against eval's own figure, each the first prediction of a fresh process on core 0
# (eval predicts once per run, so its figure is a cold one), and Python's warm calls beside them.
COLD = ("import sys, time, advice_blocks as ab; m = ab.Models.load(sys.argv[1]); s = ab.Corpus().split('test'); "
        "t = time.perf_counter(); m.predict_split(s); print(time.perf_counter() - t)")
py, ev, warm = [], [], []
for _ in range(args.repeats):
    py.append(float(subprocess.run(["taskset", "-c", "0", sys.executable, "-c", COLD, args.models], stdout=subprocess.PIPE,
                                   text=True, check=True).stdout))
    out = subprocess.run(["taskset", "-c", "0", args.blocks, "eval", "--split", "test", "--models", args.models],
                         stdout=subprocess.PIPE, text=True, check=True).stdout
    ev.append(float(re.search(r"instructions predicted, source and target, in ([0-9.]+) s", out).group(1)))
    t0 = time.perf_counter()
    models.predict_split(test)
    warm.append(time.perf_counter() - t0)
results["predict_split_s"] = {"python_cold_median": statistics.median(py), "eval_median": statistics.median(ev),
                              "ratio_cold": statistics.median(py) / statistics.median(ev),
                              "python_warm_median": statistics.median(warm)}

# 3. Image hand-over: the array itself against a PNG written and read back.
board = test.example(0)["board"]
handover, png = [], []
with tempfile.TemporaryDirectory() as d:
    f = os.path.join(d, "b.png")
    for _ in range(args.repeats * 4):
        t0 = time.perf_counter()
        img = ab.render(board, size=512)
        t1 = time.perf_counter()
        ab.write_png(img, f)
        back = ab.read_png(f)
        t2 = time.perf_counter()
        assert np.array_equal(back, img)
        handover.append(t1 - t0)
        png.append(t2 - t1)
results["image_512"] = {"render_and_handover_ms": 1e3 * statistics.median(handover),
                        "png_write_and_read_ms": 1e3 * statistics.median(png),
                        "png_round_trip_over_handover_with_render": statistics.median(png) / statistics.median(handover)}
print(json.dumps(results, indent=2))
if args.json:
    with open(args.json, "w") as f:
        json.dump(results, f, indent=2)
