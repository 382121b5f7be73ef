"""ApproximateTimeSync (being written)."""
