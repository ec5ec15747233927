"""Research diagnostics behind docs/RESULTS.md (``python -m experiments.<name>``)."""
