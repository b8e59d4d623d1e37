"""FMUs: FMI versions, instances, the pool of extracted FMUs, contracts, fingerprints and
Model Exchange."""
