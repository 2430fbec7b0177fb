"""Benchmarks, the CGT profile, the agreement with Mitsuba 3 and the ablations."""
