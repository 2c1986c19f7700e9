"""The Python package advice_blocks, built with CMake: `pip install --no-build-isolation .` (no
network: Debian's python3-pip, python3-setuptools, python3-wheel and the build dependencies that
tools/scripts/setup.sh installs). The compiled module is the CMake target advice_blocks_core, built
in a folder of its own under build/pip/ unless ADVICE_BLOCKS_BUILD_DIR names a configured CMake
build to take it from (the tests reuse theirs)."""

import os
import pathlib
import re
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

ROOT = pathlib.Path(__file__).resolve().parent
VERSION = re.search(r"project\(advice_blocks VERSION ([0-9.]+)", (ROOT / "CMakeLists.txt").read_text()).group(1)
PIP_BUILD = ROOT / "build" / "pip"


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build = pathlib.Path(os.environ.get("ADVICE_BLOCKS_BUILD_DIR") or PIP_BUILD / "cmake")
        if not (build / "CMakeCache.txt").exists():
            subprocess.check_call(["cmake", "-S", str(ROOT), "-B", str(build), "-G", "Ninja", "-DCMAKE_BUILD_TYPE=Release",
                                   "-DBLOCKS_BUILD_TESTS=OFF", "-DBLOCKS_REQUIRE_PYTHON=ON", f"-DPython_EXECUTABLE={sys.executable}"])
        subprocess.check_call(["cmake", "--build", str(build), "--target", "advice_blocks_core", "-j", str(os.cpu_count() or 1)])
        built = sorted((build / "python" / "advice_blocks").glob("_core*.so"))
        if not built:
            raise RuntimeError(f"{build}: the build made no advice_blocks/_core module")
        target = pathlib.Path(self.get_ext_fullpath(ext.name))
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(built[0], target)


class BuildPy(build_py):
    def run(self):
        super().run()
        # The version CMake writes into _version.py for the build tree, written here for the wheel.
        (pathlib.Path(self.build_lib) / "advice_blocks" / "_version.py").write_text(
            f"# Written from the project's version (CMakeLists.txt).\n__version__ = \"{VERSION}\"\n")


PIP_BUILD.mkdir(parents=True, exist_ok=True)
setup(
    name="advice-blocks",
    version=VERSION,
    description="Blocks moved from English instructions with advice, executed in physics (the Python package)",
    python_requires=">=3.9",
    install_requires=["numpy"],
    extras_require={"gym": ["gymnasium>=1.0"]},
    packages=["advice_blocks"],
    package_dir={"": "tools/python"},
    package_data={"advice_blocks": ["py.typed", "*.pyi"]},
    exclude_package_data={"advice_blocks": ["_version.py.in"]},
    ext_modules=[Extension("advice_blocks._core", sources=[])],
    cmdclass={"build_ext": CMakeBuild, "build_py": BuildPy},
    options={"build": {"build_base": str(PIP_BUILD / "setuptools")}, "egg_info": {"egg_base": str(PIP_BUILD)}},
    zip_safe=False,
)
