"""The shot library: one YAML file per shot, read by `scenarios.loader` (a package, so that the
files ship with the wheel)."""
