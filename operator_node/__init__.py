"""The operator station: a master device, a simulated human, and the operator core (to come)."""
