"""Test-wide settings. One BLAS thread: the matrices here are small (<= 26 x 26), and
on a shared 2-core machine OpenBLAS's thread pool makes the closed loops several times
slower. Set before numpy is first imported by a test module."""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
