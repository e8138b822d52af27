"""The studio: one local web server to browse the recordings of a folder, open them in the annotation tool and
the viewers, run the pipeline on them and look at the runs (``detta studio``)."""
