"""Our model and a board-centre baseline through the environment, then both scored by `blocks score`.

    PYTHONPATH=build/python /usr/bin/python3 tools/python/examples/two_models.py out/models/demo-baseline build/tools/blocks
"""
import json
import pathlib
import subprocess
import sys

import numpy as np

import advice_blocks as ab

models_dir, blocks = sys.argv[1], sys.argv[2]
split = sys.argv[3] if len(sys.argv) > 3 else "dev"
corpus = ab.Corpus()  # $BLOCKS_DATA, ./data/, ../shared/data/bisk2016/
models = ab.Models.load(models_dir)
env = ab.Env(corpus=corpus, split=split)
centre = np.array([0.0, ab.BLOCK_SIDE / 2, 0.0])  # a block resting at the table's centre

out = pathlib.Path("out/python_example")
out.mkdir(parents=True, exist_ok=True)
for name, policy in {"ours": lambda obs: models.predict(obs),
                     "centre": lambda obs: {"source": centre, "target": centre}}.items():
    lines, rewards = [], []
    for i in range(len(corpus.split(split))):
        obs, _ = env.reset(options={"index": i})
        action = policy(obs)
        _, reward, *_ = env.step(action)  # the move in physics
        rewards.append(reward)
        src, tgt = (action.source, action.target) if isinstance(action, ab.Plan) else (action["source"], action["target"])
        lines.append(json.dumps({"split": split, "index": i, "source": list(map(float, src)), "target": list(map(float, tgt))}))
    (out / f"{name}.jsonl").write_text("\n".join(lines) + "\n")
    print(f"{name}: mean placement error in physics {-np.mean(rewards):.2f} block lengths")
    subprocess.run([blocks, "score", "--split", split, "--predictions", out / f"{name}.jsonl", "--out", out / name], check=True)
