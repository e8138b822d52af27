"""Viewers of the pipeline's output: the Rerun sink and web viewer, the viser app, the Rerun importer for results
files. None of them is called by an algorithm: they consume :class:`detta_studio.types.FrameResult` s."""
