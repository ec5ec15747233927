"""User-facing checks: speed, planning time, reliability, worked examples (``python -m benchmarks.<name>``)."""
