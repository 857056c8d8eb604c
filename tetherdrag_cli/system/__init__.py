"""The bottom layer: what every writer and every compiled kernel asks of the operating system.

:mod:`.files` holds the primitives of writing a file (the same-file test, the full-disk test,
signal handlers swapped for a block, fsync, the write to a temporary file renamed into place);
:mod:`.compiled` loads compiled kernels without importing numba. Nothing here knows physics,
file formats or the command line.
"""
