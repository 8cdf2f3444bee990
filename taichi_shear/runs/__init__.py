"""A scenario file to a run directory.

yamlcheck (YAML checked with lines) -> schema (the keys) -> scenario (Scenario, load) ->
preflight (figures, arch, memory) -> runner (sequence the cases), with compute (one case, here)
or cluster (the cases and transitions on Dask; clients starts or joins the cluster) -> rundir
(stage, keep and verify each case, resume, move in), with checkpoint (the running case),
identity (which settings are the same run), manifest (what the tool wrote) and folders (which
folders a run may use); threshold is the transition finder's own folder.
"""
