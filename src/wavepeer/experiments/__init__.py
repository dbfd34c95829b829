"""The paper's experiments on the lockstep simulator: metrics, sweeps, recordings, claims."""
