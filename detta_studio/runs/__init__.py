"""Runs over whole recordings that sit above the algorithms: detection + tracking of a recording
(:mod:`.tracking`, what ``detta track`` and the demo run) and its matplotlib figure (:mod:`.figure`)."""
