"""Sweeps: many perturbed runs of one scenario on Dask (`dreamer-drake sweep`)."""
