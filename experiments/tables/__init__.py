"""One script per paper table; each also holds the claim verdicts read from its JSON."""
