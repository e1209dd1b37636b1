"""Post-processing: force-displacement and trend plots, field pictures."""
