"""The run loop: the master, the system, coupling algorithms, observers, events, checks, results."""
