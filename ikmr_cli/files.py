"""The package's file primitives, below every subpackage: atomic writes, strict npz reads and
torn-line-tolerant JSONL reads.

Every output is written under a temporary name beside its target and renamed into place when
complete, so a reader (or a rerun after a crash) sees the old file, no file, or the whole new one,
never a partial file. Every npz is read without unpickling, and every failure to read one is the
caller's exception class with a one-line message naming the file. An append-only JSONL log gets
whole lines; one whose writer was killed can end in a cut line, which readers skip.
"""

from __future__ import annotations

import io
import json
import math
import mmap
import os
import re
import struct
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ikmr_cli.errors import IkmrError, InputError, OutputError

TEMP_SUFFIX = ".tmp"  # temporary files are ``.<name>.<random>.tmp``: a rerun removes stale ones
ZIP_MAGIC = b"PK\x03\x04"


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type name when it has none)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


@contextmanager
def atomic(path: str | Path, keep_suffix: bool = False) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed onto ``path`` when the block succeeds and removed
    when it fails; ``keep_suffix``: the temporary name ends in ``path``'s suffix too (for writers that
    pick the format by it). An ``OSError`` on the way (a full disk, a read-only folder) is raised as
    :class:`OutputError` naming ``path``."""
    path = Path(path)
    suffix = TEMP_SUFFIX + (path.suffix if keep_suffix else "")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror or first_line(exc)})") from exc
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, IkmrError):
            raise OutputError(f"{path}: cannot write ({exc.strerror or first_line(exc)})") from exc
        raise


def write_text(path: str | Path, text: str) -> None:
    with atomic(path) as tmp:
        tmp.write_text(text)


# Every npz entry's timestamp (zip's earliest): the same arrays make the same bytes, whenever written.
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
# The zip records of ``save_npz`` (PKWARE APPNOTE 4.3.7, 4.3.12, 4.3.14-16), field for field what
# ``zipfile`` writes for a stored entry opened with ``force_zip64`` on a Unix host: the local header
# holds the sizes in a ZIP64 extra field; the central directory and the end record need ZIP64 only past
# ``_ZIP64_LIMIT``.
_LOCAL = struct.Struct("<4s2B4HL2L2H")
_CENTRAL = struct.Struct("<4s4B4HL2L5H2L")
_END = struct.Struct("<4s4H2LH")
_END64 = struct.Struct("<4sQ2H2L4Q")
_END64_LOCATOR = struct.Struct("<4sLQL")
_ZIP64_SIZES = struct.Struct("<HHQQ")
_ZIP64_VERSION, _UNIX, _USER_RW = 45, 3, 0o600 << 16
_ZIP64_LIMIT, _COUNT_LIMIT = (1 << 31) - 1, (1 << 16) - 1
_DOS_TIME = ZIP_EPOCH[3] << 11 | ZIP_EPOCH[4] << 5 | ZIP_EPOCH[5] // 2
_DOS_DATE = (ZIP_EPOCH[0] - 1980) << 9 | ZIP_EPOCH[1] << 5 | ZIP_EPOCH[2]
_NPY_MAGIC = b"\x93NUMPY"
_GROWTH_DIGITS = 21  # np.lib.format's GROWTH_AXIS_MAX_DIGITS


def _npy_parts(value: np.ndarray) -> tuple[bytes, np.ndarray]:
    """The .npy file of an array as (header, data bytes (N,) uint8): what ``np.save`` writes (format 1.0,
    2.0 for a header too long for it), without copying a contiguous array's data."""
    arr = np.asanyarray(value)
    if arr.dtype.hasobject:
        raise ValueError("Object arrays cannot be saved when allow_pickle=False")
    meta = np.lib.format.header_data_from_array_1_0(arr)
    data = np.ascontiguousarray(arr.T if meta["fortran_order"] else arr).reshape(-1).view(np.uint8)
    text = f"{{'descr': {meta['descr']!r}, 'fortran_order': {meta['fortran_order']!r}, 'shape': {arr.shape!r}, }}"
    if arr.shape:  # numpy's room to grow the length of the first (Fortran: last) axis in place
        text += " " * (_GROWTH_DIGITS - len(repr(arr.shape[-1 if meta["fortran_order"] else 0])))
    length = len(text) + 1  # and a newline, after spaces up to the data's alignment
    length += np.lib.format.ARRAY_ALIGN - (len(_NPY_MAGIC) + 4 + length) % np.lib.format.ARRAY_ALIGN
    if isinstance(meta["descr"], str) and length <= 0xFFFF and text.isascii():
        return _NPY_MAGIC + b"\x01\x00" + struct.pack("<H", length) + text.ljust(length - 1).encode() + b"\n", data
    header = io.BytesIO()  # a record dtype's or a long header: numpy's own writer
    try:
        np.lib.format.write_array_header_1_0(header, meta)
    except ValueError:
        header = io.BytesIO()
        np.lib.format.write_array_header_2_0(header, meta)
    return header.getvalue(), data


def save_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """The arrays as an uncompressed npz (what ``np.savez`` writes, ``np.load`` reads) at ``path``,
    atomically; the file's bytes are a function of the arrays alone (no write time inside). The archive's
    records are packed here (``_LOCAL``...) and each entry's data goes to the file as it is, checksummed
    once (``zipfile``'s writer costs more than the data's own copy on a clip's many small arrays)."""
    chunks: list[bytes | np.ndarray] = []
    central: list[bytes] = []
    offset = 0
    for key, value in arrays.items():
        header, data = _npy_parts(value)
        name = f"{key}.npy".encode()
        utf8 = 0 if name.isascii() else 0x800  # zip's flag of a UTF-8 name
        size = len(header) + data.size
        crc = zlib.crc32(data, zlib.crc32(header))
        local = _LOCAL.pack(ZIP_MAGIC, _ZIP64_VERSION, 0, utf8, zipfile.ZIP_STORED, _DOS_TIME, _DOS_DATE, crc,
                            0xFFFFFFFF, 0xFFFFFFFF, len(name), _ZIP64_SIZES.size)
        chunks += [local + name + _ZIP64_SIZES.pack(1, _ZIP64_SIZES.size - 4, size, size) + header, data]
        stored = size if size <= _ZIP64_LIMIT else 0xFFFFFFFF
        at = offset if offset <= _ZIP64_LIMIT else 0xFFFFFFFF
        big = [size, size] * (stored != size) + [offset] * (at != offset)
        extra = struct.pack(f"<HH{len(big)}Q", 1, 8 * len(big), *big) if big else b""
        central.append(_CENTRAL.pack(b"PK\x01\x02", _ZIP64_VERSION, _UNIX, _ZIP64_VERSION, 0, utf8,
                                     zipfile.ZIP_STORED, _DOS_TIME, _DOS_DATE, crc, stored, stored, len(name),
                                     len(extra), 0, 0, 0, _USER_RW, at) + name + extra)
        offset += len(chunks[-2]) + data.size
    directory = b"".join(central)
    count, start, end = len(central), offset, offset + len(directory)
    if count > _COUNT_LIMIT or start > _ZIP64_LIMIT or len(directory) > _ZIP64_LIMIT:
        directory += _END64.pack(b"PK\x06\x06", _END64.size - 12, _ZIP64_VERSION, _ZIP64_VERSION, 0, 0, count,
                                 count, len(directory), start)
        directory += _END64_LOCATOR.pack(b"PK\x06\x07", 0, end, 1)
    directory += _END.pack(b"PK\x05\x06", 0, 0, min(count, 0xFFFF), min(count, 0xFFFF),
                           min(end - start, 0xFFFFFFFF), min(start, 0xFFFFFFFF), 0)
    with atomic(path) as tmp, open(tmp, "wb") as out:
        for chunk in chunks:
            out.write(chunk)
        out.write(directory)


def save_figure(path: str | Path, fig, dpi: int = 110) -> None:
    """A matplotlib figure at ``path``, atomically, in the format its suffix names (PNG without one)."""
    with atomic(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".").lower() or "png", dpi=dpi)


class NpzReadError(InputError):
    """An npz that cannot be read (the default class of :func:`open_npz`'s errors)."""


class NpzArrays:
    """The entries of an open npz; reading one never unpickles and fails as the reader's error.

    A stored entry (as ``save_npz`` and ``np.savez`` write) is read from one map of the file: its bytes
    are checked against the entry's CRC and copied out once (``zipfile``'s reader and ``np.load`` cost
    several times the copy on a motion file's few small entries); a compressed entry is read through
    ``zipfile``, which checks its CRC."""

    def __init__(self, path: Path, zf: zipfile.ZipFile, data: mmap.mmap, error: type[IkmrError]) -> None:
        self.path, self._zip, self._data, self.error = path, zf, data, error
        self._entries = {info.filename.removesuffix(".npy"): info for info in zf.infolist()}

    @property
    def files(self) -> list[str]:
        return list(self._entries)

    def __contains__(self, key: str) -> bool:
        return key in self._entries

    def __getitem__(self, key: str) -> np.ndarray:
        info = self._info(key)
        try:
            if not self._stored(info):
                with self._zip.open(info) as entry:
                    return np.lib.format.read_array(entry, allow_pickle=False)
            data = self._entry(info)
            if zlib.crc32(data) != info.CRC:
                raise zipfile.BadZipFile(f"Bad CRC-32 for file {info.filename!r}")
            return np.array(self._array(info, data), order="K")
        except ValueError as exc:
            if "allow_pickle" in str(exc):  # numpy refuses object arrays without pickle
                raise self.error(f"{self.path}: '{key}' is an object array that would need pickle (refused)") from None
            raise self.error(f"{self.path}: unreadable .npz entry '{key}' ({first_line(exc)})") from None
        except (OSError, EOFError, zipfile.BadZipFile, zlib.error, struct.error) as exc:
            raise self.error(f"{self.path}: unreadable .npz entry '{key}' (truncated or corrupt: "
                             f"{first_line(exc)})") from None

    def mapped(self, key: str) -> np.ndarray:
        """The entry as a read-only array mapped from the file when it is stored uncompressed (as
        ``save_npz`` and ``np.savez`` write): only the parts a caller reads are read, so slice it before
        copying (a clip read at a quarter of its rate reads a quarter of its poses). The zip CRC covers
        the whole entry and is not checked on this path. A compressed entry is read as ``self[key]``."""
        info = self._info(key)
        if not self._stored(info):
            return self[key]
        try:
            return self._array(info, self._entry(info))
        except ValueError as exc:
            if "allow_pickle" in str(exc):
                return self[key]  # refused there, with the reason
            raise self.error(f"{self.path}: unreadable .npz entry '{key}' ({first_line(exc)})") from None
        except (OSError, EOFError, zipfile.BadZipFile, struct.error) as exc:
            raise self.error(f"{self.path}: unreadable .npz entry '{key}' (truncated or corrupt: "
                             f"{first_line(exc)})") from None

    def all(self) -> dict[str, np.ndarray]:
        """Every entry, read now."""
        return {key: self[key] for key in self.files}

    def _info(self, key: str) -> zipfile.ZipInfo:
        info = self._entries.get(key)
        if info is None:
            raise self.error(f"{self.path}: missing key '{key}'")
        return info

    @staticmethod
    def _stored(info: zipfile.ZipInfo) -> bool:
        return info.compress_type == zipfile.ZIP_STORED and not info.flag_bits & 0x1  # not encrypted

    def _entry(self, info: zipfile.ZipInfo) -> memoryview:
        """The stored bytes of an entry, in the map: after its local header (which gives its name's and
        extra field's lengths)."""
        at = info.header_offset
        header = self._data[at:at + _LOCAL.size]
        if len(header) < _LOCAL.size or header[:4] != ZIP_MAGIC:
            raise zipfile.BadZipFile(f"no local header for {info.filename!r}")
        *_, name, extra = _LOCAL.unpack(header)
        start = at + _LOCAL.size + name + extra
        if start + info.file_size > len(self._data):
            raise EOFError("the entry runs past the end of the file")
        return memoryview(self._data)[start:start + info.file_size]

    @staticmethod
    def _array(info: zipfile.ZipInfo, data: memoryview) -> np.ndarray:
        """The array of an entry's .npy bytes, a read-only view of them (object arrays refused)."""
        if data[:len(_NPY_MAGIC)] != _NPY_MAGIC or tuple(data[6:8]) not in ((1, 0), (2, 0)):
            raise ValueError(f"not a .npy entry of format 1.0 or 2.0 (starts {bytes(data[:8])!r})")
        prefix = len(_NPY_MAGIC) + 2 + (2 if data[6] == 1 else 4)
        end = prefix + int.from_bytes(data[8:prefix], "little")
        shape, fortran, dtype = _npy_header(bytes(data[:end]), prefix)
        if dtype.hasobject:
            raise ValueError("Object arrays cannot be loaded when allow_pickle=False")
        count = math.prod(shape)
        if end + count * dtype.itemsize > len(data):
            raise EOFError(f"{info.filename!r} holds less data than its shape {shape}")
        arr = np.frombuffer(data, dtype, count, end)
        return arr.reshape(shape[::-1]).T if fortran else arr.reshape(shape)


# The header dictionary as numpy writes it for a plain dtype: ``{'descr': '<f8', 'fortran_order': False,
# 'shape': (3, 4), }`` padded with spaces; any other header is parsed by numpy.
_NPY_HEADER = re.compile(rb"\{'descr': '([<>|=]?[a-zA-Z]\d*)', 'fortran_order': (True|False), "
                         rb"'shape': \(((?:\d+, )*\d+,?)?\), \} *\n")


def _npy_header(head: bytes, prefix: int) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, Fortran order, dtype) of an .npy header (magic, length, dictionary): the dictionary
    matched as numpy writes it (numpy's own parser, a Python literal evaluation, costs 30 us), any other
    by numpy."""
    match = _NPY_HEADER.fullmatch(head, prefix)
    if match is None:
        fp = io.BytesIO(head)
        version = np.lib.format.read_magic(fp)
        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        return read(fp)
    descr, fortran, dims = match.groups()
    shape = tuple(int(d) for d in dims.split(b",") if d.strip()) if dims else ()
    return shape, fortran == b"True", np.dtype(descr.decode())


@contextmanager
def open_npz(path: str | Path, error: type[IkmrError] = NpzReadError) -> Iterator[NpzArrays]:
    """An npz opened without pickle; a missing, non-zip, truncated or corrupt file raises ``error``
    with one line naming the file. Arrays ``mapped`` from it keep the file's map as long as they live."""
    path = Path(path)
    try:
        f = path.open("rb")
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as exc:
        raise error(f"{path}: unreadable .npz ({exc.strerror or first_line(exc)})") from None
    with f:
        try:
            magic = f.read(len(ZIP_MAGIC))
        except OSError as exc:
            raise error(f"{path}: unreadable .npz ({exc.strerror or first_line(exc)})") from None
        if magic != ZIP_MAGIC:
            raise error(f"{path}: not an .npz archive (no zip header)")
        try:
            data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
            zf = zipfile.ZipFile(f)
        except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:
            raise error(f"{path}: unreadable .npz (truncated or corrupt: {first_line(exc)})") from None
        with zf:
            try:
                yield NpzArrays(path, zf, data, error)
            finally:
                try:
                    data.close()
                except BufferError:
                    pass  # arrays mapped from it are alive: the map (and its descriptor) goes with the last


def append_jsonl(path: str | Path, value: object, fsync: bool = False) -> None:
    """Append ``value`` as one JSON line, whole or not at all: a line the disk cannot take is cut off
    again and raised as :class:`OutputError` (readers skip a line cut by a kill, see ``read_jsonl``);
    ``fsync``: on disk before returning."""
    line = (json.dumps(value) + "\n").encode("utf-8")
    try:
        with open(path, "ab", buffering=0) as fh:
            end = fh.tell()
            try:
                rest = memoryview(line)
                while rest:
                    rest = rest[fh.write(rest):]
                if fsync:
                    os.fsync(fh.fileno())
            except OSError:
                fh.truncate(end)
                raise
    except OSError as exc:
        raise OutputError(f"{path}: cannot append a record ({exc.strerror or first_line(exc)})") from exc


def read_jsonl(path: str | Path) -> Iterator[tuple[int, object]]:
    """``(line number, value)`` of each JSON line of ``path``; a line that is not JSON (the cut last
    line of a killed writer) and blank lines are skipped."""
    with open(path, encoding="utf-8", errors="replace") as fh:  # a cut multi-byte character: not JSON
        for n, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                yield n, json.loads(line)
            except json.JSONDecodeError:
                continue
