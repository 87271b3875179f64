"""``sendmmsg(2)`` and ``recvmmsg(2)``: several datagrams, one system call.

Python's socket module has neither. Why the UDP bus sends with ``sendmmsg``: on this kernel
(``PREEMPT_NONE``) a datagram that wakes the peer node lets the peer preempt the sender at
the return of its ``sendto`` when both run on one CPU; a drive sending its two TPDOs with two
``sendto`` let the controller run between them, wake up for the first, find no second and
sleep again (the drive's ``sendto`` took 84 us on average in a lockstep run, the
controller's 19 us). With both datagrams queued by one call, the peer wakes once and finds
both. Each frame is still a datagram of its own, so every receiver (python-can's own
``UdpMulticastBus``, the logger, canopen's master) reads them as before.

Why the bus logger receives with ``recvmmsg`` (``BatchReceiver``): it takes every frame of
every node, four a lockstep cycle, and a ``recvmsg`` with its timestamp costs about 3 us of
Python a frame; one ``recvmmsg`` takes up to 64 queued frames with their kernel timestamps
(``SO_TIMESTAMPNS``) for about the cost of two.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import socket

import numpy as np


class _Iovec(ctypes.Structure):
    _fields_ = [("iov_base", ctypes.c_void_p), ("iov_len", ctypes.c_size_t)]


class _Msghdr(ctypes.Structure):
    _fields_ = [("msg_name", ctypes.c_void_p), ("msg_namelen", ctypes.c_uint32),
                ("msg_iov", ctypes.POINTER(_Iovec)), ("msg_iovlen", ctypes.c_size_t),
                ("msg_control", ctypes.c_void_p), ("msg_controllen", ctypes.c_size_t),
                ("msg_flags", ctypes.c_int)]


class _Mmsghdr(ctypes.Structure):
    _fields_ = [("msg_hdr", _Msghdr), ("msg_len", ctypes.c_uint)]


def _libc(name: str, *argtypes):
    """libc's function ``name`` returning an int, with errno kept; None where libc lacks it."""
    try:
        fn = getattr(ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True), name)
    except (OSError, AttributeError):
        return None
    fn.argtypes, fn.restype = argtypes, ctypes.c_int
    return fn


_SENDMMSG = _libc("sendmmsg", ctypes.c_int, ctypes.POINTER(_Mmsghdr), ctypes.c_uint,
                  ctypes.c_int)
_RECVMMSG = _libc("recvmmsg", ctypes.c_int, ctypes.POINTER(_Mmsghdr), ctypes.c_uint,
                  ctypes.c_int, ctypes.c_void_p)


def _sockaddr(family: int, dest: tuple) -> bytes:
    """``struct sockaddr_in`` / ``sockaddr_in6`` of ``dest`` (host byte order family)."""
    if family == socket.AF_INET:
        return (family.to_bytes(2, "little") + dest[1].to_bytes(2, "big")
                + socket.inet_pton(socket.AF_INET, dest[0]) + bytes(8))
    flowinfo = dest[2] if len(dest) > 2 else 0
    scope = dest[3] if len(dest) > 3 else 0
    return (family.to_bytes(2, "little") + dest[1].to_bytes(2, "big")
            + flowinfo.to_bytes(4, "big") + socket.inet_pton(socket.AF_INET6, dest[0])
            + scope.to_bytes(4, "little"))


class BatchSender:
    """``send(datagrams)``: up to ``slots`` datagrams to ``dest`` on ``sock`` in one
    ``sendmmsg``; more, or a libc without it, or a partial send: the rest by ``sendto``."""

    MAX_DATAGRAM = 4096

    def __init__(self, sock: socket.socket, dest: tuple, slots: int = 8):
        self._sock, self._dest, self._fd = sock, dest, sock.fileno()
        name = _sockaddr(sock.family, dest)
        self._name = ctypes.create_string_buffer(name, len(name))
        self._bufs = [ctypes.create_string_buffer(self.MAX_DATAGRAM) for _ in range(slots)]
        self._iov = (_Iovec * slots)()
        self._msgs = (_Mmsghdr * slots)()
        for i, (buf, msg) in enumerate(zip(self._bufs, self._msgs)):
            self._iov[i].iov_base = ctypes.addressof(buf)
            hdr = msg.msg_hdr
            hdr.msg_name = ctypes.addressof(self._name)
            hdr.msg_namelen = len(name)
            hdr.msg_iov = ctypes.pointer(self._iov[i])
            hdr.msg_iovlen = 1

    @property
    def available(self) -> bool:
        return _SENDMMSG is not None

    def send(self, datagrams: list[bytes]) -> None:
        """Raises ``OSError`` as ``sendto`` does."""
        n = len(datagrams)
        if _SENDMMSG is None or n > len(self._bufs) or n < 2:
            for d in datagrams:
                self._sock.sendto(d, self._dest)
            return
        iov, bufs, memmove = self._iov, self._bufs, ctypes.memmove
        for i, d in enumerate(datagrams):
            memmove(bufs[i], d, len(d))
            iov[i].iov_len = len(d)
        sent = _SENDMMSG(self._fd, self._msgs, n, 0)
        if sent < 0:
            err = ctypes.get_errno()
            raise OSError(err, os.strerror(err))
        for d in datagrams[sent:]:  # a partial send (the socket buffer was full)
            self._sock.sendto(d, self._dest)


_SCM_TIMESTAMPNS = 35  # (Linux; socket.SO_TIMESTAMPNS is missing from Python's module)


class BatchReceiver:
    """``receive()``: the datagrams queued on ``sock`` now, up to ``slots``, without waiting,
    as ``(data, timestamp)`` pairs, the timestamp the kernel's ``SO_TIMESTAMPNS`` receive time
    (the socket must have it on) or None where a datagram came without it. Raises
    ``OSError`` as ``recvmsg`` does; ``available`` is False where libc has no ``recvmmsg``.

    The headers the kernel fills in are read as arrays (a field of a ctypes structure costs
    a Python object each): ``msg_controllen`` and ``msg_len`` of every ``mmsghdr``, and of
    every datagram's ancillary data the first ``cmsghdr`` and the timespec after it."""

    MAX_DATAGRAM = 4096
    CONTROL = 64  # bytes of ancillary data a datagram gets room for (a timespec needs 32)

    def __init__(self, sock: socket.socket, slots: int = 64):
        self._fd, self._slots = sock.fileno(), slots
        self._data = ctypes.create_string_buffer(slots * self.MAX_DATAGRAM)
        self._control = ctypes.create_string_buffer(slots * self.CONTROL)
        self._view = memoryview(self._data).cast("B")
        self._iov = (_Iovec * slots)()
        self._msgs = (_Mmsghdr * slots)()
        base, cbase = ctypes.addressof(self._data), ctypes.addressof(self._control)
        for i, msg in enumerate(self._msgs):
            self._iov[i].iov_base = base + i * self.MAX_DATAGRAM
            self._iov[i].iov_len = self.MAX_DATAGRAM
            hdr = msg.msg_hdr
            hdr.msg_iov = ctypes.pointer(self._iov[i])
            hdr.msg_iovlen = 1
            hdr.msg_control = cbase + i * self.CONTROL
            hdr.msg_controllen = self.CONTROL
        words = ctypes.sizeof(_Mmsghdr) // 8
        self._headers = np.frombuffer(self._msgs, dtype=np.uint64).reshape(slots, words)
        self._controllen = _Msghdr.msg_controllen.offset // 8
        self._len = _Mmsghdr.msg_len.offset // 8  # (the low half of that word: little-endian)
        self._cmsg = np.frombuffer(self._control, dtype=np.int64).reshape(slots, -1)

    @property
    def available(self) -> bool:
        return _RECVMMSG is not None

    def receive(self) -> list[tuple[bytes, float | None]]:
        n = _RECVMMSG(self._fd, self._msgs, self._slots, socket.MSG_DONTWAIT, None)
        if n < 0:
            err = ctypes.get_errno()
            if err in (errno.EAGAIN, errno.EWOULDBLOCK):
                return []
            raise OSError(err, os.strerror(err))
        headers, cmsg = self._headers[:n], self._cmsg[:n]
        lens = (headers[:, self._len] & 0xFFFFFFFF).tolist()
        # cmsghdr: len (8 bytes), level and type (4 each), then the timespec (8 + 8)
        stamped = ((headers[:, self._controllen] >= 32)
                   & (cmsg[:, 1] == (_SCM_TIMESTAMPNS << 32 | socket.SOL_SOCKET)))
        stamps = np.where(stamped, cmsg[:, 2] + cmsg[:, 3] * 1e-9, np.nan).tolist()
        headers[:, self._controllen] = self.CONTROL  # the kernel shortened it to what it wrote
        view, size = self._view, self.MAX_DATAGRAM
        return [(bytes(view[i * size:i * size + lens[i]]), None if stamp != stamp else stamp)
                for i, stamp in enumerate(stamps)]
