"""Run reports: the figures of one pipeline run (summary) and the self-contained HTML page showing them."""
