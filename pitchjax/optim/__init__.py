"""Optimizers over timing vectors.  None of them imports MuJoCo."""
