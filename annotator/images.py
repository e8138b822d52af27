"""Camera frames as image bytes for the browser, straight from the MCAP.

Compressed frames (JPEG, PNG) are served as the recording holds them, never decoded; raw frames are encoded to
JPEG once. A miss reads a window of frames ahead (they come out of the same decompressed chunk), and an LRU cache
bounded in bytes keeps what was read, so scrubbing and playing hit memory.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import cv2

from detta_studio.recording.reader import Recording

MEDIA_TYPES = {"jpeg": "image/jpeg", "jpg": "image/jpeg", "png": "image/png"}


class FrameImages:
    """Image bytes of every frame of ``recording``, by 0-based index. Thread-safe.

    ``cache_bytes``: upper bound of the bytes kept in memory. ``read_ahead``: frames read per miss.
    Frames are assumed to have distinct timestamps (as :meth:`Recording.frames` does).
    """

    def __init__(self, recording: Recording, cache_bytes: int = 256 << 20, read_ahead: int = 16) -> None:
        self._recording = recording
        self._times = recording.timestamps_ns
        self._cache: OrderedDict[int, tuple[bytes, str]] = OrderedDict()
        self._cached_bytes = 0
        self._cache_bytes = int(cache_bytes)
        self._read_ahead = max(1, int(read_ahead))
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._times)

    def get(self, index: int) -> tuple[bytes, str]:
        """(bytes, media type) of frame ``index`` (0 <= index < len)."""
        if not 0 <= index < len(self._times):
            raise IndexError(f"frame {index} out of range (0..{len(self._times) - 1})")
        with self._lock:
            hit = self._cache.get(index)
            if hit is not None:
                self._cache.move_to_end(index)
                return hit
            stop = min(len(self._times), index + self._read_ahead)
            ending_before = int(self._times[stop]) if stop < len(self._times) else None
            records = self._recording.raw_messages([self._recording.image_topic], int(self._times[index]), ending_before)
            for offset, (schema, channel, message) in enumerate(records):
                if index + offset not in self._cache:
                    self._remember(index + offset, self._encode(index + offset, schema, channel, message))
            return self._cache[index]

    def _encode(self, index: int, schema, channel, message) -> tuple[bytes, str]:
        """The message's own bytes if the browser can show them, else the decoded frame as JPEG."""
        encoded = self._recording.encoded_image(message, schema, channel)
        if encoded is not None and encoded[1].lower() in MEDIA_TYPES:
            return encoded[0], MEDIA_TYPES[encoded[1].lower()]
        rgb = self._recording.frame(index).rgb
        _, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
        return jpeg.tobytes(), "image/jpeg"

    def _remember(self, index: int, item: tuple[bytes, str]) -> None:
        self._cache[index] = item
        self._cached_bytes += len(item[0])
        while self._cached_bytes > self._cache_bytes and len(self._cache) > 1:
            _, (data, _) = self._cache.popitem(last=False)
            self._cached_bytes -= len(data)
