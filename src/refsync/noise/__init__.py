"""Switching noise: thickened switching surfaces, hazards and clocks (paper, Sec. 4)."""
