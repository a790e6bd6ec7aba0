"""A Numba CPU renderer comparing plain Gouraud, highlight-adaptive Gouraud and Phong shading."""
__version__ = "0.1.0"
