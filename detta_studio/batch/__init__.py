"""Batch runs over many recordings on a Ray cluster: ``detta batch``, ``detta sweep --engine ray``, ``bench batch``.

* :mod:`.inputs` — which recordings (a folder, a glob, a manifest with per-recording options) and the
  :class:`~detta_studio.pipeline.PipelineConfig` of each.
* :mod:`.task` — one recording: the pipeline, optional ground-truth evaluation, and its outputs in
  ``OUT/<name>/`` (``results.mcap``, ``stats.json``), written atomically; what makes a finished output valid.
* :mod:`.cluster` — connecting to Ray (a new local cluster, or an existing one) and waiting for tasks with a
  progress bar; Ctrl-C cancels them.
* :mod:`.report` — per-recording rows and the combined metrics (MOT the TrackEval way, PCO/PCKh pooled).
* :mod:`.sweep` — a filter sweep's grid spread over the cluster.

Ray does the scheduling, retries and cancellation; nothing here queues or pools work itself.
"""
