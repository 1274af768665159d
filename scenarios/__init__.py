"""Trade-off studies, the benchmark suite and runners, and the ``cinema`` command line.

Shots themselves (the YAML format, its loader and the library) are `cinema_env.shotfile`.
"""
