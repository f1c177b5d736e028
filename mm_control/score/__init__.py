"""score: ``mm_arm score``, controllers ranked on a fixed, versioned suite (above sweeps: it runs
its cases on the sweeps engine, and its fault cases in the lockstep graph)."""
