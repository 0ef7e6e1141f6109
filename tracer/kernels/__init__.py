"""Private to ``tracer``: the @njit kernels. Vectors are float64 3-tuples (they live in
registers); every function here is pure, and random state is always an argument."""
