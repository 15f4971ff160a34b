"""Plain CDR (XCDR1, what ROS 2's Fast DDS puts on the wire and rclpy's ``serialize_message``
returns): a reader and a writer, ROS-free.

A serialized message is a 4-byte encapsulation header (``00 01`` little-endian CDR, ``00 00``
big-endian, then two option bytes) and the body. Every primitive is aligned to its own size
(8-byte ones to 8) counted from the start of the body, i.e. from byte 4 of the buffer; padding
bytes are not defined (rclpy leaves them uninitialised), so two encodings of one message are
compared decoded, never byte by byte. A string is a uint32 length that counts its NUL, the
bytes, the NUL; a sequence a uint32 element count and the elements; a fixed array just the
elements.

:class:`CdrReader` reads in place: :meth:`CdrReader.array` returns a read-only numpy view of the
buffer (no copy), so a 3.5 MB payload costs microseconds. Anything that does not fit (a buffer
that ends early, a length beyond the buffer, a string without its NUL, an unknown encapsulation)
raises :class:`CdrError` saying what and at which byte.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

#: the encapsulation identifiers of plain CDR (RTPS 10.2: CDR_BE, CDR_LE)
CDR_BE = b"\x00\x00"
CDR_LE = b"\x00\x01"
HEADER_LEN = 4


class CdrError(ValueError):
    """A serialized message does not decode: truncated, a length out of range, or not plain CDR."""


_FMT = {"u8": "B", "i8": "b", "bool": "?", "u16": "H", "i16": "h", "u32": "I", "i32": "i",
        "u64": "Q", "i64": "q", "f32": "f", "f64": "d"}
#: (little-endian, big-endian) struct of each primitive kind, compiled once
_STRUCT = {k: (struct.Struct("<" + f), struct.Struct(">" + f)) for k, f in _FMT.items()}
_U32_LE = _STRUCT["u32"][0]


class CdrReader:
    """Reads one serialized message front to back.

    Args:
        data: the message's bytes (``bytes``, ``bytearray``, ``memoryview`` or a uint8 array),
            encapsulation header included.
        what: named in errors (the message type, e.g. ``"sensor_msgs/Image"``).

    Raises:
        CdrError: shorter than the encapsulation header, or not plain CDR.
    """

    __slots__ = ("buf", "pos", "end", "little", "_e", "what")

    def __init__(self, data: Any, what: str = "message") -> None:
        self.buf = data if isinstance(data, (bytes, bytearray)) else memoryview(data).cast("B")
        self.end = len(self.buf)
        self.what = what
        if self.end < HEADER_LEN:
            raise CdrError(f"{what}: {self.end} bytes, shorter than the 4-byte CDR header")
        kind = bytes(self.buf[0:2])
        if kind not in (CDR_LE, CDR_BE):
            raise CdrError(f"{what}: encapsulation {kind.hex()} is not plain CDR (0001 or 0000)")
        self.little = kind == CDR_LE
        self._e = "<" if self.little else ">"
        self.pos = HEADER_LEN

    # ------------------------------------------------------------------ primitives
    def _need(self, n: int, field: str) -> None:
        if self.pos + n > self.end:
            raise CdrError(f"{self.what}: truncated at {field!r}: needs {n} bytes at byte {self.pos}, "
                           f"the buffer has {self.end}")

    def align(self, n: int) -> None:
        """Skip the padding before an ``n``-byte primitive."""
        self.pos += -(self.pos - HEADER_LEN) % n

    def prim(self, kind: str, field: str = "?") -> Any:
        """One primitive (``u8``, ``i8``, ``bool``, ``u16``, ``i16``, ``u32``, ``i32``, ``u64``,
        ``i64``, ``f32``, ``f64``).

        Raises:
            CdrError: the buffer ends first.
        """
        st = _STRUCT[kind][0 if self.little else 1]
        size = st.size
        self.pos += -(self.pos - HEADER_LEN) % size
        if self.pos + size > self.end:
            self._need(size, field)
        (v,) = st.unpack_from(self.buf, self.pos)
        self.pos += size
        return v

    def u32(self, field: str = "?") -> int:
        """A uint32 (the commonest field: lengths, sizes)."""
        self.pos += -(self.pos - HEADER_LEN) % 4
        if self.pos + 4 > self.end:
            self._need(4, field)
        (v,) = (_U32_LE if self.little else _STRUCT["u32"][1]).unpack_from(self.buf, self.pos)
        self.pos += 4
        return v

    def u8(self, field: str = "?") -> int:
        """A uint8 (or a bool as 0/1)."""
        if self.pos + 1 > self.end:
            self._need(1, field)
        v = self.buf[self.pos]
        self.pos += 1
        return v

    def string(self, field: str = "?") -> str:
        """A string (uint32 length with the NUL, the UTF-8 bytes, the NUL).

        Raises:
            CdrError: the length runs past the buffer, or the string does not end in NUL.
        """
        n = self.u32(field)
        if n == 0:  # not what rclpy writes, but some writers encode "" so
            return ""
        self._need(n, field)
        start = self.pos
        self.pos += n
        if self.buf[start + n - 1] != 0:
            raise CdrError(f"{self.what}: string {field!r} at byte {start} does not end in NUL")
        try:
            return bytes(self.buf[start:start + n - 1]).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise CdrError(f"{self.what}: string {field!r} at byte {start} is not UTF-8 ({exc})") from None

    def array(self, dtype: str, count: int, field: str = "?") -> np.ndarray:
        """``count`` elements of ``dtype`` (a numpy kind and size, e.g. ``"f8"``, ``"u1"``) as a
        read-only view of the buffer in its byte order (aligned to the element size first).

        Raises:
            CdrError: the buffer ends first.
        """
        dt = np.dtype(dtype).newbyteorder(self._e) if np.dtype(dtype).itemsize > 1 else np.dtype(dtype)
        size = dt.itemsize
        if size > 1:
            self.align(size)
        n = count * size
        self._need(n, field)
        out = np.frombuffer(self.buf, dtype=dt, count=count, offset=self.pos)
        self.pos += n
        if out.flags.writeable:  # a bytearray's view: read-only like the bytes' one
            out.flags.writeable = False
        return out

    def sequence(self, dtype: str, field: str = "?") -> np.ndarray:
        """A sequence of a primitive (uint32 count, the elements) as :meth:`array`."""
        n = self.u32(field)
        return self.array(dtype, n, field)

    def count(self, field: str, min_size: int = 1) -> int:
        """The element count of a sequence of structs, checked against the bytes left (each
        element at least ``min_size`` bytes), so a corrupt count fails here, not in a loop.

        Raises:
            CdrError: the count cannot fit in what is left of the buffer.
        """
        n = self.u32(field)
        if n * min_size > self.end - self.pos:
            raise CdrError(f"{self.what}: {field!r} claims {n} elements at byte {self.pos}, "
                           f"only {self.end - self.pos} bytes are left")
        return n


class CdrWriter:
    """Builds one serialized message (little-endian plain CDR) front to back.

    Padding is written as zero bytes. :meth:`bytes` gives the message; for a large payload,
    :meth:`parts` gives the pieces to join around it without copying it into the writer.
    """

    __slots__ = ("chunks", "buf", "base")

    def __init__(self) -> None:
        self.buf = bytearray(CDR_LE + b"\x00\x00")
        self.chunks: list[Any] = []
        self.base = 0  # bytes already in self.chunks

    @property
    def pos(self) -> int:
        """The current offset in the message (encapsulation header included)."""
        return self.base + len(self.buf)

    def align(self, n: int) -> None:
        """Write the zero padding before an ``n``-byte primitive."""
        pad = -(self.pos - HEADER_LEN) % n
        if pad:
            self.buf += b"\x00" * pad

    def prim(self, kind: str, value: Any) -> None:
        """One primitive, ``kind`` as :meth:`CdrReader.prim`."""
        st = _STRUCT[kind][0]
        self.align(st.size)
        self.buf += st.pack(value)

    def u32(self, value: int) -> None:
        """A uint32."""
        pad = -(self.base + len(self.buf) - HEADER_LEN) % 4
        if pad:
            self.buf += b"\x00" * pad
        self.buf += _U32_LE.pack(value)

    def u8(self, value: int) -> None:
        """A uint8 (a bool as 0/1)."""
        self.buf.append(int(value) & 0xFF)

    def string(self, value: str) -> None:
        """A string: length with the NUL, UTF-8 bytes, NUL."""
        b = value.encode("utf-8")
        self.u32(len(b) + 1)
        self.buf += b + b"\x00"

    def array(self, arr: np.ndarray, dtype: str) -> None:
        """The elements of ``arr`` as little-endian ``dtype`` (a fixed-size array: no count)."""
        dt = np.dtype(dtype).newbyteorder("<")
        if dt.itemsize > 1:
            self.align(dt.itemsize)
        self.buf += np.ascontiguousarray(arr, dtype=dt).tobytes()

    def sequence(self, arr: np.ndarray, dtype: str) -> None:
        """A sequence of a primitive: the count, then :meth:`array`."""
        a = np.asarray(arr).reshape(-1)
        self.u32(a.size)
        self.array(a, dtype)

    def payload(self, data: Any, nbytes: int) -> None:
        """A large byte payload kept by reference (``bytes`` or a contiguous array): :meth:`parts`
        and :meth:`bytes` join it once. Its count must have been written before."""
        self.chunks.append(bytes(self.buf))
        self.chunks.append(data)
        self.base += len(self.buf) + int(nbytes)
        self.buf = bytearray()

    def parts(self) -> list[Any]:
        """The message as pieces, in order."""
        return [*self.chunks, bytes(self.buf)]

    def bytes(self) -> bytes:
        """The serialized message."""
        if not self.chunks:
            return bytes(self.buf)
        return b"".join(self.parts())
