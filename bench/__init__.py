"""Side-by-side benchmarks of the product against peer methods (python -m bench)."""
