"""A lean indexed message iterator for MCAP files (the hot path of reading frames).

The ``mcap`` library parses every record of every chunk it opens into Python objects; for camera frames that
costs a large share of a JPEG decode. This iterator uses the summary's chunk indexes to open only the chunks that
hold the wanted channels, and slices only the wanted messages out of them, in log-time order. It also lists one
channel's messages in file order from the chunks' message indexes (no decompression), and reads a single message
at a known place. Every chunk is checked against its CRC when it is decompressed.
"""

from __future__ import annotations

import heapq
import struct
import zlib
from collections.abc import Iterator
from typing import BinaryIO

import lz4.frame
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, ChunkIndex, Message, Schema
from mcap.summary import Summary

_CHUNK_HEADER = struct.Struct("<QQQI")  # message start, message end, uncompressed size, crc
_RECORD_HEADER = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MESSAGE_OPCODE = 0x05
_MESSAGE_INDEX_OPCODE = 0x07


class CorruptChunk(McapError):
    """A chunk whose data does not decompress or does not match its CRC."""

    def __init__(self, index: ChunkIndex, problem: str) -> None:
        super().__init__(f"chunk at byte {index.chunk_start_offset} (messages logged {index.message_start_time}.."
                         f"{index.message_end_time} ns) is corrupt: {problem}")


class ChunkReader:
    """Reads messages of chosen channels through the summary's chunk indexes.

    Keeps the most recently decompressed chunks (``cache_size``), so opening a recording, which peeks at first
    messages several times, decompresses each chunk once.
    """

    def __init__(self, stream: BinaryIO, summary: Summary, cache_size: int = 4) -> None:
        self._stream = stream
        self._summary = summary
        self._cache: dict[int, bytes] = {}
        self._cache_size = cache_size

    def _records(self, index: ChunkIndex) -> bytes:
        """The decompressed records of one chunk."""
        cached = self._cache.get(index.chunk_start_offset)
        if cached is not None:
            return cached
        self._stream.seek(index.chunk_start_offset + 9)
        raw = self._stream.read(index.chunk_length - 9)
        if len(raw) != index.chunk_length - 9:
            raise McapError(f"chunk at offset {index.chunk_start_offset} is truncated")
        try:
            _, _, uncompressed_size, crc = _CHUNK_HEADER.unpack_from(raw, 0)
            position = _CHUNK_HEADER.size
            (compression_length,) = struct.unpack_from("<I", raw, position)
            compression = raw[position + 4 : position + 4 + compression_length].decode()
            position += 4 + compression_length
            (records_length,) = struct.unpack_from("<Q", raw, position)
            records = raw[position + 8 : position + 8 + records_length]
            if compression == "zstd":
                records = zstandard.ZstdDecompressor().decompress(records, max_output_size=uncompressed_size)
            elif compression == "lz4":
                records = lz4.frame.decompress(records)
            elif compression:
                raise CorruptChunk(index, f"unsupported compression {compression!r}")
        except (struct.error, UnicodeDecodeError, zstandard.ZstdError, RuntimeError) as error:
            raise CorruptChunk(index, f"{type(error).__name__}: {error}") from None
        if len(records) != uncompressed_size:
            raise CorruptChunk(index, f"{len(records)} bytes after decompression, the header says {uncompressed_size}")
        if crc != 0 and zlib.crc32(records) != crc:
            raise CorruptChunk(index, "CRC mismatch")
        if len(self._cache) >= self._cache_size:
            self._cache.pop(next(iter(self._cache)))
        self._cache[index.chunk_start_offset] = records
        return records

    def _chunk_messages(self, index: ChunkIndex, channel_ids: set[int], starting_at: int | None,
                        ending_before: int | None) -> list[tuple[int, int, Message]]:
        """Wanted messages of one chunk as (log_time, position, Message), sorted."""
        records = self._records(index)
        view = memoryview(records)
        found = []
        offset, end = 0, len(records)
        while offset < end:
            opcode, length = _RECORD_HEADER.unpack_from(records, offset)
            offset += _RECORD_HEADER.size
            if opcode == _MESSAGE_OPCODE:
                channel_id, sequence, log_time, publish_time = _MESSAGE_HEADER.unpack_from(records, offset)
                if (channel_id in channel_ids and (starting_at is None or log_time >= starting_at)
                        and (ending_before is None or log_time < ending_before)):
                    data = bytes(view[offset + _MESSAGE_HEADER.size : offset + length])
                    found.append((log_time, offset, Message(channel_id, log_time, data, publish_time, sequence)))
            offset += length
        found.sort(key=lambda item: (item[0], item[1]))
        return found

    def _channel_ids(self, topics: list[str]) -> set[int]:
        return {c.id for c in self._summary.channels.values() if c.topic in topics}

    def messages(self, topics: list[str], starting_at: int | None = None,
                 ending_before: int | None = None) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """Yields (schema, channel, message) of ``topics`` in log-time order, within [starting_at, ending_before)."""
        channel_ids = self._channel_ids(topics)
        chunks = sorted(
            (c for c in self._summary.chunk_indexes
             if channel_ids & set(c.message_index_offsets)
             and (starting_at is None or c.message_end_time >= starting_at)
             and (ending_before is None or c.message_start_time < ending_before)),
            key=lambda c: (c.message_start_time, c.chunk_start_offset),
        )
        heap: list[tuple[int, int, int, Message]] = []
        for number, chunk in enumerate(chunks):
            # Everything logged before this chunk starts is final: no later chunk can hold an earlier message.
            while heap and heap[0][0] < chunk.message_start_time:
                yield self._with_channel(heapq.heappop(heap)[3])
            for log_time, position, message in self._chunk_messages(chunk, channel_ids, starting_at, ending_before):
                heapq.heappush(heap, (log_time, number, position, message))
        while heap:
            yield self._with_channel(heapq.heappop(heap)[3])

    def message_index(self, index: ChunkIndex, channel_id: int) -> list[tuple[int, int]]:
        """(log time, offset in the decompressed chunk) of every message of one channel in one chunk, in file
        order: from the chunk's message index record, else by scanning the chunk."""
        position = index.message_index_offsets.get(channel_id)
        if position is None:
            return self._scan(index, channel_id)
        self._stream.seek(position)
        header = self._stream.read(_RECORD_HEADER.size + 6)
        if len(header) != _RECORD_HEADER.size + 6:
            raise McapError(f"message index at byte {position} is truncated")
        opcode, _ = _RECORD_HEADER.unpack_from(header, 0)
        indexed_channel, length = struct.unpack_from("<HI", header, _RECORD_HEADER.size)
        if opcode != _MESSAGE_INDEX_OPCODE or indexed_channel != channel_id or length % 16:
            raise McapError(f"message index at byte {position} is corrupt")
        data = self._stream.read(length)
        if len(data) != length:
            raise McapError(f"message index at byte {position} is truncated")
        pairs = list(struct.iter_unpack("<QQ", data))
        pairs.sort(key=lambda pair: pair[1])
        return pairs

    def _scan(self, index: ChunkIndex, channel_id: int) -> list[tuple[int, int]]:
        """(log time, offset) of one channel's messages in a chunk, read from its records."""
        records = self._records(index)
        found, offset = [], 0
        while offset < len(records):
            opcode, length = _RECORD_HEADER.unpack_from(records, offset)
            if opcode == _MESSAGE_OPCODE:
                message_channel, _, log_time, _ = _MESSAGE_HEADER.unpack_from(records, offset + _RECORD_HEADER.size)
                if message_channel == channel_id:
                    found.append((log_time, offset))
            offset += _RECORD_HEADER.size + length
        return found

    def message_at(self, index: ChunkIndex, offset: int) -> tuple[Schema | None, Channel, Message]:
        """The message record at ``offset`` of the decompressed chunk, as (schema, channel, message)."""
        records = self._records(index)
        try:
            opcode, length = _RECORD_HEADER.unpack_from(records, offset)
            if opcode != _MESSAGE_OPCODE or offset + _RECORD_HEADER.size + length > len(records):
                raise CorruptChunk(index, f"no message record at offset {offset}")
            start = offset + _RECORD_HEADER.size
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEADER.unpack_from(records, start)
        except struct.error as error:
            raise CorruptChunk(index, f"message at offset {offset}: {error}") from None
        data = bytes(records[start + _MESSAGE_HEADER.size : start + length])
        if channel_id not in self._summary.channels:
            raise CorruptChunk(index, f"message at offset {offset} names an unknown channel {channel_id}")
        return self._with_channel(Message(channel_id, log_time, data, publish_time, sequence))

    def last_log_time(self, topic: str) -> int | None:
        """Log time of the last message on ``topic`` (opens only the chunks that end last), or None."""
        channel_ids = self._channel_ids([topic])
        chunks = sorted((c for c in self._summary.chunk_indexes if channel_ids & set(c.message_index_offsets)),
                        key=lambda c: c.message_end_time, reverse=True)
        latest = None
        for chunk in chunks:
            if latest is not None and chunk.message_end_time < latest:
                break
            messages = self._chunk_messages(chunk, channel_ids, None, None)
            if messages:
                latest = max(latest or 0, messages[-1][0])
        return latest

    def _with_channel(self, message: Message) -> tuple[Schema | None, Channel, Message]:
        channel = self._summary.channels[message.channel_id]
        return self._summary.schemas.get(channel.schema_id), channel, message
