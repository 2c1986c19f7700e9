"""The Python package advice_blocks against the blocks program: the same corpus, the same
predictions, the same episode records; errors with the program's messages."""

import json
import shutil
import threading

import numpy as np
import pytest

import advice_blocks as ab
from conftest import DATA, blocks, read_json


@pytest.fixture(scope="module")
def corpus():
    return ab.Corpus(DATA)


def test_corpus_examples_and_stats_match_the_program(corpus, tmp_path):
    assert ab.Corpus().data_dir == corpus.data_dir  # found through $BLOCKS_DATA as the program finds it
    dev, test = corpus.split("dev"), corpus.split("test")
    assert (len(dev), len(test)) == (360, 720)
    assert len(test.moves) == 80 and test.moves[0] == (0, 9)
    ex = corpus.example("test", 17)
    assert ex["board"].shape == (10, 3) and ex["board"].dtype == np.float64
    assert ex["source"].shape == (3,) and isinstance(ex["instruction"], str) and ex["instruction"]
    assert ex["index"] == 17 and ex["split"] == "test" and isinstance(ex["task"], str)
    # The moved block's gold source is where that block stands on the board.
    assert np.array_equal(ex["board"][ex["moved_block"]], ex["source"])
    src, tgt = test.gold()
    assert src.shape == (720, 3) and np.array_equal(src[17], ex["source"]) and np.array_equal(tgt[17], ex["target"])
    out = tmp_path / "stats.json"
    blocks("data", "stats", "--data", DATA, "--json-file", out)
    assert corpus.stats() == {**read_json(out), "data": corpus.data_dir}
    with pytest.raises(ValueError, match="split 'nosuch'"):
        corpus.split("nosuch")
    with pytest.raises(IndexError, match=r"index 720 outside the test split \(0..719\)"):
        corpus.example("test", 720)
    with pytest.raises(RuntimeError, match="nowhere: no trainset_blank.json.gz there"):
        ab.Corpus(tmp_path / "nowhere")


def test_predict_split_equals_the_programs_predictions(corpus, baseline_dir, tmp_path):
    preds = tmp_path / "p.jsonl"
    blocks("eval", "--split", "test", "--models", baseline_dir, "--predictions-out", preds, "--data", DATA)
    lines = [json.loads(l) for l in preds.read_text().splitlines()]
    models = ab.Models.load(baseline_dir)
    assert models.name == "M2" and not models.takes_advice
    src, tgt = models.predict_split("test", corpus)
    assert src.shape == tgt.shape == (720, 3)
    assert np.array_equal(src, np.array([l["source"] for l in lines]))  # bit for bit
    assert np.array_equal(tgt, np.array([l["target"] for l in lines]))
    # One instruction at a time (the single-instruction LSTM path `blocks episode` takes) agrees
    # with the batched pass to float32 rounding; its records are checked against `episode` below.
    ex = corpus.example("test", 5)
    plan = models.predict(ex["board"], ex["instruction"])
    assert np.allclose(plan.source, src[5], atol=1e-6) and np.allclose(plan.target, tgt[5], atol=1e-6)


def _without_volatile(record):
    record = dict(record)
    record["physics"] = {k: v for k, v in record["physics"].items() if k != "wall_seconds"}
    record.pop("images", None)
    return record


@pytest.mark.parametrize("index", [0, 133, 719])
def test_env_step_with_our_plan_records_what_blocks_episode_records(corpus, baseline_dir, tmp_path, index):
    out = tmp_path / f"ep{index}"
    blocks("episode", "--models", baseline_dir, "--split", "test", "--index", index, "--out", out, "--data", DATA)
    expected = read_json(out / "episode.json")
    models = ab.Models.load(baseline_dir)
    env = ab.Env(models=models, corpus=corpus)
    obs, info = env.reset(options={"split": "test", "index": index})
    assert obs["instruction"] == corpus.example("test", index)["instruction"]
    assert info["index"] == index
    obs2, reward, terminated, truncated, record = env.step(models.predict(obs))
    assert _without_volatile(record) == _without_volatile(expected)
    assert terminated and not truncated
    assert reward == -record["physics"]["placement_error_vs_gold"]
    assert reward == pytest.approx(-np.linalg.norm(np.array(record["physics"]["rest_position"]) - np.array(record["gold"]["target"])) / ab.BLOCK_SIDE)
    assert obs2["board"].shape == (20, 3) and obs2["mask"].sum() == 10 and not obs2["board"][10:].any()
    with pytest.raises(RuntimeError, match="the episode is over"):
        env.step(None)


def test_env_takes_points_and_refuses_bad_actions_with_clear_messages(corpus):
    env = ab.Env(corpus=corpus, split="dev")
    with pytest.raises(RuntimeError, match="step before reset"):
        env.step({"source": [0, 0.0762, 0], "target": [0.3, 0.0762, 0.3]})
    obs, info = env.reset(seed=3)
    obs_again, info_again = ab.Env(corpus=corpus, split="dev").reset(seed=3)
    assert info["index"] == info_again["index"]  # seeded draws repeat
    with pytest.raises(ValueError, match="not finite"):
        env.step({"source": [float("nan"), 0.0762, 0], "target": [0, 0.0762, 0]})
    with pytest.raises(ValueError, match="not keys"):
        env.step({"source": [0, 0.0762, 0]})
    with pytest.raises(ValueError, match="a Plan or a dict"):
        env.step([0, 0, 0])
    with pytest.raises(ValueError, match="has no models"):
        env.step(None)
    with pytest.raises(ValueError, match=r"index 360 outside the dev split \(0..359\)"):
        env.reset(options={"index": 360})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"idx": 3})
    # Gold points: the block is grasped and comes to rest near the gold target.
    env.reset(options={"index": 12})
    gold = corpus.example("dev", 12)
    _, reward, terminated, _, record = env.step({"source": gold["source"], "target": gold["target"]})
    assert terminated and reward > -0.5 and record["physics"]["grasped_block"] == gold["moved_block"]
    # The success the program defines (agent/success.h): the right block, at rest within 1 block length.
    assert record["physics"]["right_block"] and record["physics"]["success"]
    env.reset(options={"index": 12})
    _, reward, _, _, record = env.step({"source": gold["source"], "target": np.array(gold["target"]) + [2 * ab.BLOCK_SIDE, 0, 0]})
    assert record["physics"]["right_block"] and not record["physics"]["success"] and reward < -1


def test_whole_task_mode_carries_the_board_over_ten_moves(corpus, tmp_path):
    out = tmp_path / "task"
    blocks("task", "--split", "dev", "--index", 1, "--gold", "--out", out, "--data", DATA)
    task = read_json(out / "task.json")
    env = ab.Env(corpus=corpus, split="dev", whole_task=True, instruction_set=2)
    obs, info = env.reset(options={"index": 1})
    steps, terminated = 0, False
    while not terminated:
        gold = env.gold()  # the move's gold on the board as the physics left it
        obs, reward, terminated, _, record = env.step({"source": gold["source"], "target": gold["target"]})
        expected = task["moves"][steps]
        assert record["physics"]["rest_position"] == expected["record"]["physics"]["rest_position"], steps
        assert record["index"] == gold["index"] == corpus.split("dev").moves[10 * 1 + steps][0] + 2
        assert record["drift"] == expected["drift"], steps
        steps += 1
        assert (obs["instruction"] == "") == terminated
    assert steps == len(task["moves"]) == 10


def test_images_are_handed_over_as_arrays_and_round_trip_through_png(corpus, tmp_path):
    env = ab.Env(corpus=corpus, split="dev", images=True, image_size=128)
    obs, _ = env.reset(options={"index": 0})
    img = obs["image"]
    assert img.shape == (128, 128, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20  # a drawn board, not a blank
    ex = corpus.example("dev", 0)
    obs2, *_ = env.step({"source": ex["source"], "target": ex["target"]})
    assert obs2["image"].shape == (128, 128, 3) and not np.array_equal(obs2["image"], img)  # the block moved
    board = ab.render(ex["board"], view="perspective", size=200)
    assert board.shape == (200, 200, 3)
    ab.write_png(board, tmp_path / "b.png")
    assert np.array_equal(ab.read_png(tmp_path / "b.png"), board)
    with pytest.raises(ValueError, match="view 'side'"):
        ab.render(ex["board"], view="side")
    with pytest.raises(ValueError, match=r"block 1 at \(nan"):
        ab.render(np.array([[0, 0.0762, 0], [np.nan, 0.0762, 0]]))
    with pytest.raises(ValueError, match=r"\(n, 3\) array"):
        ab.render(np.zeros((4, 2)))


def test_errors_carry_the_programs_messages(baseline_dir, tmp_path):
    missing = tmp_path / "nomodels"
    r = blocks("eval", "--split", "dev", "--models", missing, "--data", DATA, check=False)
    assert r.returncode == 2
    with pytest.raises(RuntimeError) as e:
        ab.Models.load(missing)
    assert str(e.value) in r.stdout  # the very message the program prints
    models = ab.Models.load(baseline_dir)
    board = np.array([[0, 0.0762, 0], [0.3, 0.0762, 0.3]])
    with pytest.raises(ValueError, match="these models take no advice"):
        models.advise(board, "move the block", "the target is in the lower left")
    with pytest.raises(ValueError, match="no restrictive grounding model"):
        models.ground("the target is in the lower left", [[0, 0.0762, 0]])
    with pytest.raises(ValueError, match=r"block 0 at \(5"):
        models.predict([[5, 0.0762, 0]], "move it")


def test_advice_and_grounding_through_an_m5_pair(m5_dir, corpus):
    models = ab.Models.load(m5_dir)
    assert models.takes_advice and models.advice == "M5"
    ex = corpus.example("test", 90)
    plan = models.advise(ex["board"], ex["instruction"], "The target is in the lower left.")
    t = plan.coordinate("target")
    assert len(t["advice"]) == 1 and t["advice"][0]["kind"] == "restrictive" and t["advice"][0]["followed"]
    assert plan.target[0] < 0 and plan.target[2] < 0  # followed into the lower left
    g = models.ground("the target is in the lower left", [[-0.5, 0.0762, -0.5], [0.5, 0.0762, 0.5]])
    assert g["kind"] == "restrictive" and g["inside"][0] > 0.9 > 0.1 > g["inside"][1]
    with pytest.raises(ValueError, match="not understood"):
        models.ground("florp wibble", [[0, 0.0762, 0]])
    with pytest.raises(ValueError, match="outside the table's box"):
        models.ground("the target is in the lower left", [[1e308, 0, 0]])
    # Far off the board the grounding models extrapolate ("move it left" at
    # (5, 0, 5) moved the point right): refused.
    with pytest.raises(ValueError, match=r"point \(5, 0, 5\) m is outside the table's box"):
        models.ground("the target is in the lower left", [[5, 0, 5]])
    # What the reader made of the words, in the plan and in ground's answer.
    plan = models.advise(ex["board"], ex["instruction"], "It should wind up in the lower left.")
    step = plan.coordinate("target")["advice"][0]
    assert step["read_as"] == "the lower left" and step["ignored"] == ["should", "wind", "up"]
    assert step["grounded_as"] == "In the lower left."
    assert models.ground("over on the right", [[0.5, 0.0762, 0]])["read_as"] == "the right half"
    with pytest.raises(ValueError, match="contradicts itself"):
        models.advise(ex["board"], ex["instruction"], "the lower upper left")
    # A protocol's points, as `eval --predictions-out` writes them (one way to run a pair).
    src, tgt = models.predict_split("test", corpus, protocol="M5")
    assert src.shape == tgt.shape == (720, 3)


# An instruction with no word the models know got the all-unknown guess, silently.
def test_an_instruction_with_no_known_word_is_refused_unless_allowed(baseline_dir, corpus):
    models = ab.Models.load(baseline_dir)
    ex = corpus.example("test", 3)
    for text in ["!!!", "\U0001F642\U0001F642", "\u5de6\u4e0b", "\u200b\u200b", "florp zibble"]:
        with pytest.raises(ValueError, match="has no word these models know"):
            models.predict(ex["board"], text)
    plan = models.predict(ex["board"], "florp zibble", allow_unknown_words=True)
    assert plan.known_words == (0, 2)
    assert models.predict(ex["board"], ex["instruction"]).known_words[0] > 0


def test_two_environments_step_in_parallel_threads_as_they_do_one_after_the_other(corpus, baseline_dir):
    models = [ab.Models.load(baseline_dir) for _ in range(2)]
    indices = [[3, 50, 200, 333], [7, 99, 250, 300]]

    def run(k, out):
        env = ab.Env(corpus=corpus, split="test", models=models[k])
        for i in indices[k]:
            obs, _ = env.reset(options={"index": i})
            out.append(_without_volatile(env.step(None)[4]))

    sequential = [[], []]
    for k in range(2):
        run(k, sequential[k])
    parallel = [[], []]
    threads = [threading.Thread(target=run, args=(k, parallel[k])) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert parallel == sequential


def test_the_readme_example_runs_and_scores_both_models(baseline_dir, tmp_path):
    import os
    import pathlib
    import subprocess
    import sys

    script = pathlib.Path(os.environ["BLOCKS_SOURCE_DIR"]) / "tools" / "python" / "examples" / "two_models.py"
    r = subprocess.run([sys.executable, script, baseline_dir, os.environ["BLOCKS_BINARY"], "dev"], cwd=tmp_path,
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert r.returncode == 0, r.stdout
    ours = read_json(tmp_path / "out/python_example/ours/score.json")
    centre = read_json(tmp_path / "out/python_example/centre/score.json")
    assert ours["n"] == centre["n"] == 360
    # The centre baseline's figures are the corpus's own trivial floor (`data stats`).
    floor = ab.Corpus(DATA).stats()["splits"]["dev"]["board_centre"]
    assert centre["rows"][0]["source"]["mean"] == pytest.approx(floor["source"]["mean"], abs=1e-12)
    assert ours["rows"][0]["target"]["mean"] < centre["rows"][0]["target"]["mean"] + 1.0


def test_a_block_that_tips_off_the_tables_edge_is_counted_as_fallen(corpus):
    # Found by a hostile pass: released near the top edge beside another block (dev 36, target
    # z = 0.91 m, inside the table and not clamped), the moved block tipped off the table and the
    # record said fallen 0.
    env = ab.Env(corpus=corpus, split="dev")
    env.reset(options={"index": 36})
    _, reward, _, _, record = env.step({"source": env.gold()["source"], "target": [0.233557, 0.0762, 0.91]})
    if record["physics"]["rest_position"][1] < 0:
        assert record["physics"]["fallen"] >= 1
    else:  # the physics kept it on the table: then it lies on it
        assert record["physics"]["rest_position"][1] > 0.07
    assert reward == -record["physics"]["placement_error_vs_gold"]


def test_hostile_inputs_found_by_review_are_refused_with_clear_errors(corpus, baseline_dir, tmp_path):
    models = ab.Models.load(baseline_dir)
    board = corpus.example("dev", 0)["board"]
    with pytest.raises(TypeError, match="the instruction must be a str, not NoneType"):
        models.predict(board, None)
    with pytest.raises(TypeError, match="must be a str, not bytes"):
        models.predict(board, b"move it")
    with pytest.raises(TypeError, match="advice must be a str or a list of str, not int"):
        models.advise(board, "move it", 5)
    with pytest.raises(ValueError, match="not float64"):
        ab.write_png(np.full((4, 4, 3), 0.5), tmp_path / "f.png")
    with pytest.raises(TypeError, match="whole number, not bool"):
        corpus.example("dev", True)
    with pytest.raises(IndexError, match=r"index 1000000000000 outside the dev split \(0..359\)"):
        corpus.example("dev", 10**12)
    env = ab.Env(corpus=corpus, split="dev")
    with pytest.raises(ValueError, match=r"index 9223372036854775808 outside the dev split \(0..359\)"):
        env.reset(options={"index": 2**63})
    with pytest.raises(ValueError, match="image_size 0"):
        ab.Env(corpus=corpus, images=True, image_size=0)
    with pytest.raises(ValueError, match="size 100000"):
        ab.render(board, size=10**5)
    env.close()
    with pytest.raises(RuntimeError, match="the environment is closed"):
        env.reset(options={"index": 0})


def test_registers_with_gymnasium_where_it_is_importable(tmp_path):
    # Debian has no gymnasium package: a stand-in module with its registry API checks the call.
    import os
    import subprocess
    import sys

    (tmp_path / "gymnasium.py").write_text(
        "registry = {}\n"
        "def register(id, entry_point):\n"
        "    registry[id] = entry_point\n")
    code = ("import gymnasium, advice_blocks, importlib; ep = gymnasium.registry['AdviceBlocks-v0']; print(ep); "
            "module, name = ep.split(':'); assert getattr(importlib.import_module(module), name) is advice_blocks.Env")
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{os.environ['PYTHONPATH']}")
    r = subprocess.run([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert r.returncode == 0, r.stdout
    assert r.stdout.strip() == "advice_blocks.env:Env"


def test_models_of_an_unfinished_training_are_refused_unless_allowed(baseline_dir, tmp_path):
    """A folder whose training was killed before its end (here: its log removed, as
    a kill before the last epoch leaves it) is refused by name, or loaded with a warning when asked."""
    killed = tmp_path / "killed"
    shutil.copytree(baseline_dir, killed)
    (killed / "train_log.json").unlink()
    with pytest.raises(RuntimeError, match=r"the training of its models did not finish \(source model: 1 of 1 epochs done"):
        ab.Models.load(killed)
    with pytest.warns(RuntimeWarning, match="did not finish"):
        models = ab.Models.load(killed, allow_unfinished=True)
    assert "no train_log.json" in models.unfinished
    assert ab.Models.load(baseline_dir).unfinished == ""
    with pytest.raises(TypeError):
        ab.Models.load(killed, allow_unfinished="yes")


def test_a_corpus_file_that_does_not_match_its_sha256sums_is_refused(tmp_path):
    """SHA256SUMS beside the data is checked when a split is loaded."""
    for f in ("trainset_blank.json.gz", "testset_blank.json.gz", "SHA256SUMS"):
        shutil.copyfile(f"{DATA}/{f}", tmp_path / f)
    shutil.copyfile(f"{DATA}/testset_blank.json.gz", tmp_path / "devset_blank.json.gz")  # another split under dev's name
    with pytest.raises(RuntimeError, match="devset_blank.json.gz: its SHA-256"):
        ab.Corpus(tmp_path).split("dev")
    assert len(ab.Corpus(tmp_path, verify=False).split("dev")) == 720
    assert len(ab.Corpus(tmp_path).split("test")) == 720


def test_an_ensemble_folder_loads_as_one_model_and_predicts_what_eval_does(corpus, tmp_path):
    members = []
    for seed in (1, 2):
        d = tmp_path / f"auto-seed{seed}"
        blocks("train", "auto", "--epochs", "1", "--seed", str(seed), "--out", d, "--data", DATA)
        members.append(d)
    ens = tmp_path / "ens"
    blocks("ensemble", "--out", ens, "--members", *members)
    models = ab.Models.load(ens)
    assert models.name == "auto x2" and models.ensemble_size == 2 and not models.takes_advice
    assert ab.Models.load(members[0]).ensemble_size == 0
    assert models.fingerprint.endswith(",ensemble=median") and "+" in models.fingerprint
    preds = tmp_path / "p.jsonl"
    blocks("eval", "--split", "dev", "--models", ens, "--predictions-out", preds, "--data", DATA)
    lines = [json.loads(l) for l in preds.read_text().splitlines()]
    src, tgt = models.predict_split("dev", corpus)
    assert np.array_equal(src, np.array([l["source"] for l in lines]))
    assert np.array_equal(tgt, np.array([l["target"] for l in lines]))
    (ens / "ensemble.json").write_text('{"kind": "ensemble"')
    with pytest.raises(RuntimeError, match="ensemble.json"):
        ab.Models.load(ens)


def test_compare_returns_the_programs_verdict_and_intervals(corpus, baseline_dir, tmp_path):
    base, preds = tmp_path / "base.json", tmp_path / "p.jsonl"
    blocks("eval", "--split", "dev", "--models", baseline_dir, "--json", base, "--predictions-out", preds, "--data", DATA)
    # Every target moved a block length further from its gold: worse beyond doubt, as `blocks compare
    # --fail-if-worse` says (exit 1).
    with open(preds) as f, open(tmp_path / "worse.jsonl", "w") as o:
        for line in f:
            p = json.loads(line)
            t, gold = np.array(p["target"]), np.array(corpus.example("dev", p["index"])["target"])
            p["target"] = list(t + ab.BLOCK_SIDE * (t - gold) / np.linalg.norm(t - gold))
            o.write(json.dumps(p) + "\n")
    blocks("score", "--split", "dev", "--predictions", tmp_path / "worse.jsonl", "--out", tmp_path / "worse", "--data", DATA)
    new = tmp_path / "worse" / "score.json"
    program = blocks("compare", base, new, "--fail-if-worse", "--figures", "target-mean", "--json", tmp_path / "v.json", check=False)
    assert program.returncode == 1, program.stdout
    r = ab.compare(base, new, fail_if_worse=True, figures=["target-mean"])
    assert r == read_json(tmp_path / "v.json")
    assert r["gate"]["worse"] and r["gate"]["figures"][0]["verdict"] == "fail"
    assert r["gate"]["figures"][0]["ci95"][0] > 0.1
    same = ab.compare(base, base, fail_if_worse=True)
    assert not same["gate"]["worse"] and all(f["noise"] for f in same["gate"]["figures"])
    assert "gate" not in ab.compare(base, new)
    with pytest.raises(ValueError, match="--margin nan: not a finite number"):
        ab.compare(base, new, fail_if_worse=True, margin=float("nan"))
    with pytest.raises(ValueError, match="no such figure"):
        ab.compare(base, new, fail_if_worse=True, figures="target-max")
    with pytest.raises(ValueError, match="has no per-instruction placement"):
        ab.compare(base, new, fail_if_worse=True, figures="placement-mean")
    with pytest.raises(ValueError, match="need --fail-if-worse"):
        ab.compare(base, new, margin=0.2)
