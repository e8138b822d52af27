"""The annotation tool: a FastAPI server over one recording and its SQLite annotation store, the browser front end
in ``web/``, and ground truth in and out (MOTChallenge, COCO keypoints, PoseTrack-style JSON, the project's JSON,
and the ``/detta/gt/...`` channels of an MCAP).

Modules: :mod:`annotator.model` (the annotation record and its checks), :mod:`annotator.store` (SQLite, edit log,
undo/redo), :mod:`annotator.interpolate` (filling frames between keyframes), :mod:`annotator.prefill` (rows from
ground-truth or pipeline-result channels), :mod:`annotator.formats` (files in and out), :mod:`annotator.images`
(JPEG bytes straight from the MCAP), :mod:`annotator.wire` (the REST API's bodies and answers),
:mod:`annotator.routes` (the REST API and the static UI, as routers), :mod:`annotator.app` (the app factory and its
Host/Origin guards), :mod:`annotator.server` (serving it on a socket).
"""
