"""The one place where curling spells its Numba options.

Kernels are compiled with ``cache=True`` so that a new process loads them from disk instead of
recompiling; ``error_model="numpy"`` lets float division by zero give inf/nan instead of raising (which would put a
branch in every division and stop LLVM from vectorising the loops; kernels guard their removable
singularities explicitly). ``fastmath`` stays off (the profiles have removable singularities that fast-math
reassociation can turn into NaN).
"""
from numba import njit

#: scalar helpers and serial kernels
jit = njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
#: array drivers with a big outer loop (``numba.prange``)
pjit = njit(cache=True, fastmath=False, nogil=True, error_model="numpy", parallel=True)
#: tiny helpers inlined into their callers
ijit = njit(cache=True, fastmath=False, nogil=True, error_model="numpy", inline="always")
