"""Analyses: periodic orbits and basins, curve intensity, synchronization measures, prevalence."""
