"""Scenarios as data: TOML and SSP reading, parameters, events, inputs, names, paths."""
