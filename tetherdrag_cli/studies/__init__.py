"""What a user asks of the physics: convergence in N_E, checks, validation, batches, trajectories."""
