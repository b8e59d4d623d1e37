"""Fault-injection tests (issue 6): run with the rest of the suite."""
