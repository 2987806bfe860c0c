"""The compiled side: the engine templates, code generation, the kernel cache and the one
adapter to them; the only package that imports Numba."""
