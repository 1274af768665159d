"""Policies that map an observation to a normalised action: MPCC, heuristics, RL glue."""
