"""Closed loops without networking: the single-vehicle driver and the batch engine."""
