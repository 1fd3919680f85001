"""Tree rollouts (the NIFTY paper's Algorithm 1): grow motions backwards in time from an
anchor pose with a time-reversed motion model, prune branches that collide with the
object, float, go through the floor, take an unnatural pose or stand still, and play
every surviving root-to-leaf path forwards into a dataset sample."""
