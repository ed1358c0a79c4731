"""The calbench command line."""

import sys

from bench.cli.blas_start import one_blas_thread

one_blas_thread(sys.argv)  # before numpy loads OpenBLAS (bench.cli.blas_start)

from bench.cli.main import main  # noqa: E402

__all__ = ["main"]
