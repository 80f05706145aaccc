"""Training: one trainer for every stage (vision, plug-in, from scratch), single process or torchrun."""
