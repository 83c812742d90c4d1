"""The native Gamma kernel, sca_gym/boundary/_native.c (everything else is in pyproject.toml).

Optional: where it does not compile the package still installs and Gamma uses the numba
kernel. Built with the numpy headers for its Python entry point, and with pthreads for
the worker thread of the IK's constraint rows (_native_rows.h).
"""

import numpy
from setuptools import Extension, setup

setup(ext_modules=[Extension(
    "sca_gym.boundary._native", ["sca_gym/boundary/_native.c"],
    depends=["sca_gym/boundary/_native_kernel.h", "sca_gym/boundary/_native_rows.h",
             "sca_gym/boundary/_native_batch.h", "sca_gym/boundary/_native_certify.h",
             "sca_gym/boundary/_native_points.h"],
    include_dirs=[numpy.get_include()],
    # -fno-trapping-math: GCC if-converts the points stage's selects (a distance's floor,
    # the closest points' clamps) and vectorises those loops on AVX2 too; the kernel
    # never reads the FP exception flags, and its results are bit for bit the same
    extra_compile_args=["-O3", "-ffp-contract=fast", "-fno-math-errno", "-fno-trapping-math",
                        "-Wno-psabi", "-pthread"],
    extra_link_args=["-pthread"],
    optional=True)])
