"""OpenCL kernels, one folder per family; installed as the package data ``streamsim.kernels``."""
