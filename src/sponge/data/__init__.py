"""Contact datasets: the HDF5 format, deterministic press draws, generation with resume, reading."""
