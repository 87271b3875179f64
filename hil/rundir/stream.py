"""Node tables on disk: Arrow IPC stream files (``NODE.arrow``), written block by block.

A file is the Arrow IPC *stream* format (``pyarrow.ipc.open_stream`` reads it): the schema,
then one record batch per block (the data writer makes one every 1000 rows or 0.5 s,
whichever comes first), then the end-of-stream marker. Every column is float64, as the rows
are; the blocks' buffers are zstd-compressed (level ``ZSTD_LEVEL``, Arrow's own buffer
compression, which every Arrow reader undoes): on a 1-minute run's tables 2.6 x smaller for
the controller and 2.1 x for the drive (zstd 1: 2.6 x, 2.0 x; lz4: 2.2 x, 1.7 x), at
0.6-2.7 us a row in the data writer, a process of its own away from the loop. The schema's metadata holds ``format``, ``node`` and ``columns`` (JSON); each field's
metadata its ``unit`` where ``schema.UNITS`` knows it.

Cut short, a file still reads up to its last complete block (``read_stream``):

- each message is written body first and its 8-byte prefix (continuation marker and
  length) last, with ``pwrite``. Until the prefix is there, a reader finds zeros at that
  place (the space is reserved with ``posix_fallocate``, which reads as zeros, or a hole),
  and zeros are the end of a stream to Arrow: a block half written is never read;
- a file that simply ends early (no reservation) ends in a message Arrow cannot finish
  reading: ``read_stream`` stops before it.

A complete file ends with the end-of-stream marker exactly at its size; ``read_stream``
says whether the file was complete.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hil.errors import RunDirError
from hil.rundir.schema import UNITS, Schema, Table

FORMAT = "crane-hil node table 1"
EOS = b"\xff\xff\xff\xff\x00\x00\x00\x00"
# Bytes beyond the values, measured with pyarrow 26 (46 columns: schema 4.2 kB, 2.3 kB a
# batch; compressed, 3.4 kB a batch of 10 rows of random values, which zstd cannot shrink),
# rounded up; the reservation assumes at least 100 rows a block on average.
SCHEMA_BYTES_PER_COLUMN, BATCH_BYTES_PER_COLUMN, FIXED_BYTES = 128, 64, 4096
MIN_ROWS_PER_BLOCK = 100
ZSTD_LEVEL = 3


def reserve_bytes(ncols: int, rows: int) -> int:
    """Bytes a table of ``rows`` x ``ncols`` needs on disk, overhead included."""
    blocks = rows // MIN_ROWS_PER_BLOCK + 2
    return (FIXED_BYTES + SCHEMA_BYTES_PER_COLUMN * ncols + rows * ncols * 8
            + blocks * (FIXED_BYTES // 4 + BATCH_BYTES_PER_COLUMN * ncols))


def arrow_schema(node: str, columns: tuple[str, ...]):
    import pyarrow as pa

    fields = [pa.field(c, pa.float64(), metadata={"unit": UNITS[c]} if c in UNITS else None)
              for c in columns]
    return pa.schema(fields, metadata={"format": FORMAT, "node": node,
                                       "columns": json.dumps(list(columns))})


class StreamFile:
    """Writes one node's table into an open file descriptor, block by block."""

    def __init__(self, fd: int, node: str, columns: tuple[str, ...]):
        import io

        import pyarrow as pa
        import pyarrow.ipc as ipc

        self._pa = pa
        self.fd = fd
        self.columns = tuple(columns)
        self.schema = arrow_schema(node, self.columns)
        self.offset = 0
        self.rows = 0
        self._message(self.schema.serialize().to_pybytes())
        # Arrow serialises a compressed batch only through a stream writer: one into memory,
        # whose messages are taken out one by one (its own schema, at its first batch, left
        # out: the file has its schema already).
        self._buffer = io.BytesIO()
        self._encoder = ipc.new_stream(self._buffer, self.schema, options=ipc.IpcWriteOptions(
            compression=pa.Codec("zstd", ZSTD_LEVEL)))
        self._schema_pending = True

    def _encoded(self, batch) -> bytes:
        """``batch`` as one compressed IPC message."""
        self._encoder.write_batch(batch)
        data = self._buffer.getvalue()
        self._buffer.seek(0)
        self._buffer.truncate()
        if self._schema_pending:  # continuation marker, metadata length, metadata: no body
            data = data[8 + int.from_bytes(data[4:8], "little"):]
            self._schema_pending = False
        return data

    def _message(self, data: bytes) -> None:
        """Body first, the 8-byte prefix last: until then a reader sees the end here."""
        if len(data) > 8:
            self._pwrite(data[8:], self.offset + 8)
        self._pwrite(data[:8], self.offset)
        self.offset += len(data)

    def _pwrite(self, data: bytes, offset: int) -> None:
        view = memoryview(data)
        while view:
            n = os.pwrite(self.fd, view, offset)
            view, offset = view[n:], offset + n

    def write(self, block: np.ndarray) -> None:
        """One record batch of ``block`` (rows x columns)."""
        if not len(block):
            return
        pa = self._pa
        arrays = [pa.array(np.ascontiguousarray(block[:, i])) for i in range(len(self.columns))]
        batch = pa.RecordBatch.from_arrays(arrays, schema=self.schema)
        self._message(self._encoded(batch))
        self.rows += len(block)

    def close(self) -> int:
        """Writes the end-of-stream marker; returns the file's length (the caller truncates)."""
        self._pwrite(EOS, self.offset)
        self.offset += len(EOS)
        return self.offset


def write_table(path: str | Path, node: str, table: Table) -> Path:
    """A whole table as one file of the same format (one block), e.g. a finished run's."""
    path = Path(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        f = StreamFile(fd, node, table.columns)
        f.write(table.array)
        os.ftruncate(fd, f.close())
    finally:
        os.close(fd)
    return path


@dataclass
class StreamContent:
    """What a node table file holds: its table (None without a complete schema), the units
    of its columns, and whether it was complete (closed by its writer) or cut short."""

    table: Table | None
    units: dict[str, str] = field(default_factory=dict)
    complete: bool = False


def read_stream(path: str | Path, columns: tuple[str, ...] | None = None) -> StreamContent:
    """Reads a node table file, a file cut short up to its last complete block; ``columns``:
    only those of them the file has, in that order (default: all).

    Two passes over the file, block by block: the first counts the rows, the second copies
    each block's columns into the one array that holds them, so a reader holds what it asked
    for once, and one block (``_open`` says how it reads). A 10-minute run's summary read
    its tables in 842 MB of RSS in all, 271 MB so."""
    import pyarrow as pa
    import pyarrow.ipc as ipc

    path = Path(path)
    rows, whole, schema = _count_rows(path)
    if schema is None:
        return StreamContent(None)  # cut before its schema was complete
    names = tuple(schema.names) if columns is None else tuple(
        c for c in columns if c in schema.names)
    index = [schema.names.index(c) for c in names]
    array = np.empty((rows, len(names)))
    done = 0
    for batch in _batches(path, rows):
        for j, i in enumerate(index):
            array[done:done + batch.num_rows, j] = batch.column(i).to_numpy(
                zero_copy_only=False)
        done += batch.num_rows
    node = (schema.metadata or {}).get(b"node", b"").decode() or path.stem
    units = {f.name: f.metadata[b"unit"].decode() for f in schema
             if f.metadata and b"unit" in f.metadata and f.name in names}
    complete = whole and _ends_with_eos(path, path.stat().st_size)
    return StreamContent(Table(Schema(node, names), array), units, complete)


def _open(path: Path):
    """(the file, a stream reader or None). A plain Python file, read one message at a time:
    neither a memory map (Arrow's reader touched a third of the pages of a 222 MB table even
    for one column, and mapped pages count in the RSS) nor Arrow's own file (its pool kept
    what it read: 250 MB of RSS for a 10-minute drive table of 67 MB)."""
    import pyarrow as pa
    import pyarrow.ipc as ipc

    try:
        source = open(path, "rb")  # noqa: SIM115 - closed by the callers' with
    except OSError as exc:
        raise RunDirError(f"{path}: cannot read: {exc}") from exc
    try:
        return source, ipc.open_stream(source)
    except (pa.ArrowInvalid, OSError):
        return source, None


def _count_rows(path: Path):
    """(rows in the whole blocks, whether the stream ended exactly at the file's size, its
    schema or None)."""
    import pyarrow as pa

    source, reader = _open(path)
    with source:
        if reader is None:
            return 0, False, None
        rows, ended = 0, False
        try:
            while True:
                rows += reader.read_next_batch().num_rows
        except StopIteration:
            ended = True
        except (pa.ArrowInvalid, OSError):
            pass  # a message cut short: the blocks before it are whole
        return rows, ended and source.tell() == os.fstat(source.fileno()).st_size, reader.schema


def _batches(path: Path, rows: int):
    """The blocks again, up to ``rows`` rows (what the first pass found whole)."""
    source, reader = _open(path)
    with source:
        seen = 0
        while seen < rows:
            batch = reader.read_next_batch()
            seen += batch.num_rows
            yield batch


def _ends_with_eos(path: Path, size: int) -> bool:
    if size < len(EOS):
        return False
    with open(path, "rb") as f:
        f.seek(size - len(EOS))
        return f.read() == EOS
