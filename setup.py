"""Packaging: everything is in pyproject.toml but one build step.

``build_py`` also compiles the numba kernels (``core.kernels.warm()``) into the package being
built, beside each kernel module (``core/kernels/__pycache__``), so that ``pip install .``
ships them and a first ``sketchx demo`` loads them instead of compiling (~7 s of CPU;
``docs/performance.md``, *Start-up*). numba keys its cache on the source's content, the
function's bytecode, the numba version and this machine's CPU, so the shipped kernels are
found where they were built for; anywhere else numba compiles them at first use as before.
"""
from __future__ import annotations

import os
import subprocess
import sys

from setuptools import setup
from setuptools.command.build_py import build_py


class build_py_with_kernels(build_py):
    """``build_py``, then the kernels compiled into the build's package (skipped, with a
    note, where numba is not importable, and for an editable install or with
    ``SKETCHX_NO_KERNEL_CACHE`` set: they then compile at first use)."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get("SKETCHX_NO_KERNEL_CACHE"):
            return               # an editable install: the kernels cache beside the source at first use
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        # the build's package first; then pip's build environment (numba, numpy), which pip
        # hands the build through PYTHONPATH
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [os.path.abspath(self.build_lib),
                                                          os.environ.get("PYTHONPATH")]))
        env["NUMBA_DISABLE_JIT"] = "0"
        code = "from core import kernels; kernels.warm()"
        r = subprocess.run([sys.executable, "-c", code], cwd=self.build_lib, env=env,
                           capture_output=True, text=True)
        if r.returncode != 0:
            print(f"sketch-express: kernels not compiled ahead (they compile at first use): "
                  f"{r.stderr.strip()[-300:]}", file=sys.stderr)
        else:
            print("sketch-express: kernels compiled into the package (core/kernels/__pycache__)", file=sys.stderr)


setup(cmdclass={"build_py": build_py_with_kernels})
