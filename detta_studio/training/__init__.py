"""Training of the analysis models and the labels they learn from, read from recordings: head orientation
(:mod:`.head_data`, :mod:`.head`) and the 8-joint skeleton (:mod:`.skeleton`). Above ``analyze/``: inference never
imports this package."""
