"""Many runs: campaigns, tunes, their executors (local, Dask), pages."""
