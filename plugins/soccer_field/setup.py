"""Build of the plugin's compiled kernel (``mapmatch_soccer_field/_ckernels.c``).

The metadata is in pyproject.toml; this file only adds the C extension module
``mapmatch_soccer_field._ckernels``, built at install time. Plain CPython C API and the
buffer protocol (no numpy headers); the same flags as the core's kernels (-O2, no
fast-math, no FMA contraction).
"""

import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

UNIX_FLAGS = ["-O2", "-ffp-contract=off", "-fno-fast-math"]
MSVC_FLAGS = ["/O2", "/fp:precise"]


class BuildExt(build_ext):
    """build_ext with the floating-point flags of the compiler in use (appended last)."""

    def build_extensions(self):
        flags = MSVC_FLAGS if self.compiler.compiler_type == "msvc" else UNIX_FLAGS
        for ext in self.extensions:
            ext.extra_compile_args = [*flags, *ext.extra_compile_args]
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "mapmatch_soccer_field._ckernels",
            sources=["mapmatch_soccer_field/_ckernels.c"],
            depends=["mapmatch_soccer_field/buffers.h"],
            include_dirs=["mapmatch_soccer_field"],
            libraries=[] if sys.platform == "win32" else ["m"],
        )
    ],
    cmdclass={"build_ext": BuildExt},
)
