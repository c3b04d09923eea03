"""Residual generation: the Lipschitz observer of thesis Ch. 7 and its helpers."""
