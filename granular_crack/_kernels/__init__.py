"""Compiled kernels (numba). Plain arrays and scalars in, preallocated arrays out.

Nothing here knows about the object model; ``granular_crack.engine`` validates
and prepares the arrays. Every kernel has a plain NumPy twin in
``granular_crack.engine.reference`` that the tests compare it with.
"""
