"""A scenario file to a run directory.

yamlcheck (YAML checked with lines) -> schema (the keys) -> scenario (Scenario, load) ->
preflight (figures, arch, memory) -> runner (sequence the cases) with compute (one case) or
cluster (the cases on Dask) -> rundir (stage, keep, verify, move in; with checkpoint, identity
and manifest) ; threshold (the transition finder's own folder).
"""
