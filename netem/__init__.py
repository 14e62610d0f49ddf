"""Network impairment models (pure, seeded) and the virtual channel of the lockstep simulation."""
