"""Design-time robustness analysis (paper §3-5): pure functions, no I/O."""
