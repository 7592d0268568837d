"""Learning from segmented demonstrations: the task model (Psi, templates, goals) and the action models."""
