from . import _threads  # noqa: F401  first: one BLAS/OpenMP thread before numpy loads
