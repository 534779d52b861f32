"""Datasets of synchronized FPV/TPV trajectories: HDF5 layout, collection, samplers."""
