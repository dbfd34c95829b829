"""Virtual-time simulation: the core's peer worlds stepped in lockstep with simulated links."""
