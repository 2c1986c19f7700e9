"""`pip install` of the package as a user does it: a venv with the system's packages, `pip install
--no-build-isolation .` (no network), then an import with no PYTHONPATH from another folder; and a
wheel (`pip wheel`) installed into a second venv. The compiled module is taken from the tests' own
CMake build (ADVICE_BLOCKS_BUILD_DIR), so no second build is made.

    /usr/bin/python3 tests/tools/python/check_pip_install.py SOURCE_DIR BUILD_DIR WORK_DIR
"""
import os
import shutil
import subprocess
import sys

source, build, work = sys.argv[1:4]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
env["ADVICE_BLOCKS_BUILD_DIR"] = build
env["PIP_NO_INDEX"] = "1"  # (no network: everything comes from this machine)
if not env.get("BLOCKS_DATA"):  # the corpus, as the other tests find it
    for d in (os.path.join(source, "data"), os.path.join(source, "..", "shared", "data", "bisk2016")):
        if os.path.exists(os.path.join(d, "trainset_blank.json.gz")):
            env["BLOCKS_DATA"] = os.path.abspath(d)
            break


def run(*cmd, cwd=work):
    r = subprocess.run(list(cmd), cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if r.returncode != 0:
        sys.exit(f"FAILED: {' '.join(cmd)} exited {r.returncode}:\n{r.stdout[-3000:]}")
    return r.stdout


check = ("import advice_blocks as ab, os, sys; import numpy as np\n"
         "assert ab.__file__.startswith(sys.prefix), ab.__file__\n"
         "assert ab.__version__.count('.') == 2\n"
         "assert 'observation_space' in ab.Env.__doc__ + (ab.env.__doc__ or '')\n"
         "assert os.path.exists(os.path.join(os.path.dirname(ab.__file__), '_core.pyi'))\n"
         "env = ab.Env(split='dev'); obs, info = env.reset(seed=1)\n"
         "obs, r, term, trunc, rec = env.step(env.action_space.sample()); assert env.observation_space.contains(obs)\n"
         "print(ab.__version__, ab.__file__)\n")
for name in ("venv", "wheel_venv"):
    run("/usr/bin/python3", "-m", "venv", "--system-site-packages", os.path.join(work, name))
pip = os.path.join(work, "venv", "bin", "pip")
run(pip, "install", "--no-build-isolation", source)
print(run(os.path.join(work, "venv", "bin", "python"), "-c", check).strip())
run(pip, "wheel", "--no-build-isolation", "--no-deps", "-w", os.path.join(work, "wheels"), source)
wheels = [f for f in os.listdir(os.path.join(work, "wheels")) if f.endswith(".whl")]
if len(wheels) != 1:
    sys.exit(f"FAILED: pip wheel made {wheels}")
run(os.path.join(work, "wheel_venv", "bin", "pip"), "install", os.path.join(work, "wheels", wheels[0]))
print(run(os.path.join(work, "wheel_venv", "bin", "python"), "-c", check).strip())
print("pip install: the package installs into a venv and from a wheel, and imports without PYTHONPATH")
