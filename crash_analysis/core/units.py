"""Unit conversions used where people read numbers (tables, log lines, plots); SI inside."""

KMH_PER_MPS = 3.6  # km/h in one m/s
