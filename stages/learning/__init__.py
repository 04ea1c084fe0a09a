"""Learning stages: train, score and ensemble the outcome models."""
