"""Files in and out: case files, HDF5 states and results, awebox exports, synthetic states."""
