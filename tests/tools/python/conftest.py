"""Fixtures for the Python package's tests: the corpus found as the C++ tests find it, the `blocks`
program (BLOCKS_BINARY, set by ctest), and small model pairs trained once per session."""

import json
import os
import pathlib
import subprocess

import pytest


def _data_dir():
    if os.environ.get("BLOCKS_DATA"):
        return os.environ["BLOCKS_DATA"]
    source = pathlib.Path(os.environ.get("BLOCKS_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[3]))
    for d in (source / "data", source.parent / "shared" / "data" / "bisk2016"):
        if (d / "trainset_blank.json.gz").exists():
            return str(d)
    raise RuntimeError(f"blocks-world data not found beside {source} (set BLOCKS_DATA)")


DATA = _data_dir()
os.environ["BLOCKS_DATA"] = DATA  # so that Corpus() with no argument finds it too


def blocks(*args, check=True):
    """Runs the blocks program; returns its CompletedProcess (stdout and stderr merged)."""
    binary = os.environ.get("BLOCKS_BINARY")
    if not binary:
        raise RuntimeError("BLOCKS_BINARY is not set (ctest sets it)")
    r = subprocess.run([binary, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"blocks {' '.join(map(str, args))} exited {r.returncode}:\n{r.stdout}")
    return r


@pytest.fixture(scope="session")
def data_dir():
    return DATA


@pytest.fixture(scope="session")
def baseline_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("models") / "baseline"
    blocks("train", "baseline", "--epochs", "1", "--out", d, "--data", DATA)
    return d


@pytest.fixture(scope="session")
def m5_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("m5")
    blocks("train", "grounding", "--kind", "restrictive", "--steps", "3000", "--coordinate-scale", "200", "--out", root,
           "--eval-points", "1000")
    d = root / "m5"
    blocks("train", "advice", "--protocol", "M5", "--epochs", "1", "--grounding", root / "restrictive.blkm", "--out", d,
           "--data", DATA)
    return d


def read_json(path):
    with open(path) as f:
        return json.load(f)
