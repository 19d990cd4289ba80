"""Files that leave the program: HDF5 results, and sample files."""
