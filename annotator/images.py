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
    Frame ``i`` is the recording's ``i``-th image message (:meth:`Recording.image_records`), whatever the timestamps.
    """

    def __init__(self, recording: Recording, cache_bytes: int = 256 << 20, read_ahead: int = 16) -> None:
        self._recording = recording
        self._frames = len(recording)
        self._cache: OrderedDict[int, tuple[bytes, str]] = OrderedDict()
        self._cached_bytes = 0
        self._cache_bytes = int(cache_bytes)
        self._read_ahead = max(1, int(read_ahead))
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return self._frames

    def get(self, index: int) -> tuple[bytes, str]:
        """(bytes, media type) of frame ``index`` (0 <= index < len)."""
        if not 0 <= index < self._frames:
            raise IndexError(f"frame {index} out of range (0..{self._frames - 1})")
        with self._lock:
            hit = self._cache.get(index)
            if hit is not None:
                self._cache.move_to_end(index)
                return hit
            for frame, schema, channel, message in self._recording.image_records(index, index + self._read_ahead):
                if frame not in self._cache:
                    self._remember(frame, self._encode(frame, schema, channel, message))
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
