"""Build of the compiled kernels: each stage's ``_ckernels.c`` → ``mapmatch.<stage>._ckernels``.

The metadata is in pyproject.toml; this file only adds the C extension modules, built by
setuptools at install time (``pip install .`` or ``pip install -e .``) so that nothing
compiles at run time. They use the plain CPython C API and the buffer protocol: the build
needs a C compiler and the Python headers, not numpy.

The kernels keep the arithmetic of their reference (numba, until the port; bit for bit):
-O2 with no fast-math, no -march=native and no contraction of a * b + c into a fused
multiply-add. On x86 with GCC or Clang each kernel is also compiled for SSE4.1 (a function
attribute, not a flag; see mapmatch/_native/common.h) and the module picks that build at
import when the CPU has SSE4.1: the same bits, faster rounding.
"""

import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

UNIX_FLAGS = ["-O2", "-ffp-contract=off", "-fno-fast-math"]
MSVC_FLAGS = ["/O2", "/fp:precise"]
STAGES = ("geometry", "features", "fitness", "search", "polish", "levelling")


class BuildExt(build_ext):
    """build_ext with the floating-point flags of the compiler in use (appended last, so
    they override the interpreter's own optimisation level)."""

    def build_extensions(self):
        flags = MSVC_FLAGS if self.compiler.compiler_type == "msvc" else UNIX_FLAGS
        for ext in self.extensions:
            ext.extra_compile_args = [*flags, *ext.extra_compile_args]
        super().build_extensions()


def kernels(stage: str) -> Extension:
    return Extension(
        f"mapmatch.{stage}._ckernels",
        sources=[f"mapmatch/{stage}/_ckernels.c"],
        depends=["mapmatch/_native/common.h", "mapmatch/_native/buffers.h"],
        include_dirs=["mapmatch/_native"],
        libraries=[] if sys.platform == "win32" else ["m"],
    )


setup(ext_modules=[kernels(s) for s in STAGES], cmdclass={"build_ext": BuildExt})
