"""Contact laws for spheres, one family per module; ``model`` composes them into kernels."""
