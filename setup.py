"""pip install --no-build-isolation . : the Python module `mopt` (docs/python.md).

The extension mopt._mopt is built by the project's CMake (target mopt_python) in $MOPT_BUILD_DIR, default ./build
(configured here when it is not yet), for the interpreter that runs pip; the package is runtime/python/mopt/ plus the
FlatBuffers code generated from graphs/schema/mopt.fbs (mopt.fb). Nothing is downloaded.
"""
import glob
import os
import re
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = os.path.dirname(os.path.abspath(__file__))


def version():
    with open(os.path.join(ROOT, "CMakeLists.txt")) as f:
        return re.search(r"project\(mopt VERSION ([0-9.]+)", f.read()).group(1)


def cached(build_dir, name):
    try:
        with open(os.path.join(build_dir, "CMakeCache.txt")) as f:
            for line in f:
                if line.startswith(name + ":"):
                    return line.split("=", 1)[1].strip()
    except OSError:
        pass
    return None


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build_dir = os.path.abspath(os.environ.get("MOPT_BUILD_DIR", os.path.join(ROOT, "build")))
        # The interpreter itself, also when pip runs in a virtual environment (same ABI).
        python = os.path.realpath(getattr(sys, "_base_executable", None) or sys.executable)
        have = cached(build_dir, "MOPT_PYTHON")
        configure = ["cmake", "-S", ROOT, "-B", build_dir]
        if have is None:
            configure += ["-DCMAKE_BUILD_TYPE=Release"]
            if shutil.which("ninja"):
                configure += ["-G", "Ninja"]
        if have is None or os.path.realpath(have) != python:
            configure += [f"-DMOPT_PYTHON={python}"]
            subprocess.check_call(configure)
        jobs = os.environ.get("MOPT_JOBS", str(os.cpu_count() or 1))
        subprocess.check_call(["cmake", "--build", build_dir, "--target", "mopt_python", "-j", jobs])
        built = glob.glob(os.path.join(build_dir, "python", "mopt", "_mopt*.so"))
        if not built:
            raise RuntimeError(f"{build_dir}: the build made no python/mopt/_mopt*.so (is pybind11-dev installed? "
                               "see the 'mopt python module' line of the CMake configure output)")
        target = self.get_ext_fullpath(ext.name)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        shutil.copyfile(built[0], target)
        # mopt.fb: the generated FlatBuffers code, next to the extension.
        fb = os.path.join(os.path.dirname(target), "fb")
        shutil.rmtree(fb, ignore_errors=True)
        shutil.copytree(os.path.join(build_dir, "generated", "python", "mopt", "fb"), fb,
                        ignore=shutil.ignore_patterns("__pycache__"))


# setuptools' own files (build/lib.*, mopt.egg-info) under the CMake build folder, not in the checkout.
_work = os.path.join(os.path.abspath(os.environ.get("MOPT_BUILD_DIR", os.path.join(ROOT, "build"))), "setuptools")
os.makedirs(_work, exist_ok=True)

setup(
    name="mopt",
    version=version(),
    description="Multi-Object Panoptic Tracking (PanopticTrackNet) on the CPU: the mopt runtime from Python",
    python_requires=">=3.8",
    install_requires=["numpy"],
    packages=["mopt"],
    package_dir={"mopt": "runtime/python/mopt"},
    package_data={"mopt": ["py.typed", "*.pyi"]},
    ext_modules=[Extension("mopt._mopt", sources=[])],
    cmdclass={"build_ext": CMakeBuild},
    zip_safe=False,
    options={"build": {"build_base": _work}, "egg_info": {"egg_base": os.path.relpath(_work, ROOT)}},
)
