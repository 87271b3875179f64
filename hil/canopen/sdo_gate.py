"""Which SDO requests canopen's ``SdoServer`` may be handed: the ones it can take without
failing on the frame itself.

``SdoServer.on_request`` (canopen 2.4) unpacks the command byte before its own error handling
(a 0-byte request raised ``struct.error`` out of it and ended the drive, the run ``node_lost``),
and its abort packs the multiplexer of the last transfer, None before the first one (an upload
segment as the first request raised again from its error handler). CiA 301 says what a server
does with these frames instead:

- an SDO frame has 8 data bytes (CiA 301 7.2.4.3): any other length is no request, and gets no
  answer (the multiplexer it would name is not there);
- a segment (download ccs 0, upload ccs 3) continues the transfer of its kind that an initiate
  opened; with none open, and for the unused ccs 7, the server answers abort 0x05040001
  (command specifier not valid or unknown, CiA 301 table 22) naming the request's multiplexer.

``SdoGate.check_length(data)`` and ``check(data)`` say which (a ``FrameError``, which the node
counts; the abort, if one is due, is sent first); ``SdoGate.after(data)`` follows the transfer the server opened or closed.
Whether a transfer is open is read from the server's segment buffer, which canopen makes anew
for each segmented initiate: the one internal this touches, checked once (``internal``).
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import canopen

from hil.canopen.cia301 import ABORT_COMMAND_SPECIFIER
from hil.errors import FrameError, internal

SDO_BYTES = 8
_ABORT = struct.Struct("<BHBL")
# client command specifiers (the top 3 bits of the first byte, CiA 301 7.2.4.3)
_DOWNLOAD_SEGMENT, _DOWNLOAD, _UPLOAD, _UPLOAD_SEGMENT, _BLOCK_UPLOAD = 0x00, 0x20, 0x40, 0x60, 0xA0
_UNUSED_CCS = 0xE0
_LAST_SEGMENT = 0x01  # c bit of a download segment: no more segments


class SdoGate:
    """The frames one SDO server gets: ``check`` before ``server.on_request``, ``after``
    once it returned. ``reply(data)`` sends an SDO reply (COB-ID 0x580 + node id)."""

    def __init__(self, name: str, server, reply: Callable[[bytes], None]):
        if not hasattr(server, "_buffer"):
            raise internal("canopen", canopen.__version__, "SdoServer._buffer (its segments)")
        self.name = name
        self._server = server
        self._reply = reply
        self._open = None       # the ccs of the open segmented transfer's segments, or None
        self._buffer = None     # the server's segment buffer when the request came

    def check_length(self, data: bytes) -> None:
        """Raises ``FrameError`` for a frame that is no SDO request (not 8 bytes)."""
        if len(data) != SDO_BYTES:
            raise FrameError(f"{self.name}: SDO request of {len(data)} bytes (CiA 301: "
                             f"{SDO_BYTES}): not answered", value=bytes(data),
                             allowed=str(SDO_BYTES))

    def check(self, data: bytes) -> None:
        """Raises ``FrameError`` for an 8-byte request the server must not be handed, after
        sending the abort CiA 301 asks for."""
        ccs = data[0] & 0xE0
        if ccs == _UNUSED_CCS or (ccs in (_DOWNLOAD_SEGMENT, _UPLOAD_SEGMENT)
                                  and ccs != self._open):
            self._open = None
            self._reply(_ABORT.pack(0x80, *struct.unpack_from("<HB", data, 1),
                                    ABORT_COMMAND_SPECIFIER))
            what = "unused command specifier" if ccs == _UNUSED_CCS else (
                f"{'download' if ccs == _DOWNLOAD_SEGMENT else 'upload'} segment with no "
                "such transfer open")
            raise FrameError(f"{self.name}: SDO {what} (command 0x{data[0]:02X}): abort "
                             f"0x{ABORT_COMMAND_SPECIFIER:08X}", value=bytes(data))
        self._buffer = self._server._buffer

    def after(self, data: bytes) -> None:
        """The transfer the request just handled opened, continued or closed."""
        ccs, server = data[0] & 0xE0, self._server
        if ccs in (_DOWNLOAD, _UPLOAD, _BLOCK_UPLOAD):  # a new buffer: segments follow
            opened = server._buffer is not self._buffer
            self._open = (None if not opened else
                          _DOWNLOAD_SEGMENT if ccs == _DOWNLOAD else _UPLOAD_SEGMENT)
        elif ccs == _DOWNLOAD_SEGMENT and data[0] & _LAST_SEGMENT:
            self._open = None
        elif ccs == _UPLOAD_SEGMENT and not server._buffer:  # the last segment went out
            self._open = None
        elif ccs not in (_DOWNLOAD_SEGMENT, _UPLOAD_SEGMENT):  # an abort, a block download
            self._open = None
