"""softarm_model: large-strain continuum model of a tendon-driven soft arm."""
