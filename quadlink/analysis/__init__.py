"""Step metrics, the time-optimal (bang-bang) bound, plots."""
