"""Studies over many cases: the open -> closed transition refined row by row (transition), the
paper's scaling laws fitted to a run (laws/), and the engine's speed against scipy (bench)."""
