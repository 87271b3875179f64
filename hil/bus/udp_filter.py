"""A kernel socket filter that drops a node's own frames before they are queued.

The UDP multicast bus loops every datagram back to every socket in the group, its sender's
included: a node received two of its own frames a cycle in lockstep, each a system call and
a Python frame just to be dropped. ``own_frames_filter(own_ids)`` is a classic BPF program
(``SO_ATTACH_FILTER``, one per socket: no other receiver is affected) that drops a datagram
laid out as python-can's ``pack_message`` lays a frame (``udp.py``: a map of 11 keys, the
timestamp first, the identifier at a fixed offset) whose identifier is one of ``own_ids``;
anything else passes (and ``UdpBus.recv`` still checks the identifier). The filter sees the
UDP header first (8 bytes), then the datagram.
"""

from __future__ import annotations

import ctypes
import socket
from collections.abc import Iterable

SO_ATTACH_FILTER = getattr(socket, "SO_ATTACH_FILTER", 26)
SO_DETACH_FILTER = getattr(socket, "SO_DETACH_FILTER", 27)
_UDP_HEADER = 8
_MAP_AT, _ARB_KEY_AT, _ID_AT = 0, 20, 35  # in python-can's packing (udp.py: _HEAD, _ARB)
_LD_B, _LD_H, _LD_LEN = 0x30, 0x28, 0x80  # BPF_LD | BPF_B/H | BPF_ABS, BPF_LD | BPF_W | BPF_LEN
_JEQ, _JGE, _RET = 0x15, 0x35, 0x06  # BPF_JMP | BPF_JEQ/JGE | BPF_K, BPF_RET | BPF_K
ACCEPT, DROP = 0xFFFFFFFF, 0


class _Insn(ctypes.Structure):
    _fields_ = [("code", ctypes.c_uint16), ("jt", ctypes.c_uint8), ("jf", ctypes.c_uint8),
                ("k", ctypes.c_uint32)]


class _Prog(ctypes.Structure):
    _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(_Insn))]


def own_frames_filter(own_ids: Iterable[int]) -> list[tuple[int, int, int, int]]:
    """The program as (code, jt, jf, k): ``DROP`` for a frame of ``own_ids`` in python-can's
    layout (identifier as msgpack: a positive fixint, 0xcc + 1 byte, 0xcd + 2 bytes; larger
    identifiers are never dropped here), ``ACCEPT`` for everything else."""
    ids = sorted(set(own_ids))
    fix = [i for i in ids if i < 0x80]
    u8 = [i for i in ids if 0x80 <= i <= 0xFF]
    u16 = [i for i in ids if 0x100 <= i <= 0xFFFF]
    at = _UDP_HEADER
    # (code, target if true, target if false, k) with targets "next", "accept", "drop", "u8",
    # "u16" resolved below
    body = [(_LD_LEN, None, None, 0), (_JGE, "next", "accept", at + _ID_AT + 3),
            (_LD_B, None, None, at + _MAP_AT), (_JEQ, "next", "accept", 0x8B),
            (_LD_B, None, None, at + _ARB_KEY_AT), (_JEQ, "next", "accept", 0xAE),
            (_LD_B, None, None, at + _ID_AT)]
    body += [(_JEQ, "drop", "next", i) for i in fix]
    body += [(_JEQ, "u8", "next", 0xCC), (_JEQ, "u16", "accept", 0xCD)]
    labels = {"u8": len(body)}
    body += [(_LD_B, None, None, at + _ID_AT + 1)] + [(_JEQ, "drop", "next", i) for i in u8]
    body.append((_RET, None, None, ACCEPT))
    labels["u16"] = len(body)
    body += [(_LD_H, None, None, at + _ID_AT + 1)] + [(_JEQ, "drop", "next", i) for i in u16]
    labels["accept"] = len(body)
    body.append((_RET, None, None, ACCEPT))
    labels["drop"] = len(body)
    body.append((_RET, None, None, DROP))

    def offset(i: int, target) -> int:
        if target in (None, "next"):
            return 0
        return labels[target] - i - 1

    return [(code, offset(i, jt), offset(i, jf), k) for i, (code, jt, jf, k) in enumerate(body)]


def attach(sock: socket.socket, own_ids: Iterable[int]) -> None:
    """Attaches the filter of ``own_ids`` to ``sock`` (none: detaches it). ``OSError`` when
    the kernel refuses."""
    ids = frozenset(own_ids)
    if not ids:
        try:
            sock.setsockopt(socket.SOL_SOCKET, SO_DETACH_FILTER, 0)
        except OSError:
            pass  # none attached
        return
    program = own_frames_filter(ids)
    insns = (_Insn * len(program))(*[_Insn(*p) for p in program])
    prog = _Prog(len(program), ctypes.cast(insns, ctypes.POINTER(_Insn)))
    sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, bytes(prog))
