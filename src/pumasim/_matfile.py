"""A structural check of a MAT-file (level 5) before scipy reads it.

scipy's ``loadmat`` is not hardened against damaged files (its docstring says so): an
element whose data-type code is out of range indexes past a table of pointers in its C
reader, and the interpreter dies (a segfault; one single-byte change in about 30 did it to
a pumasim recording). :func:`check` walks the file's elements with bounds checks and
refuses, with a reason, anything the reader would not handle safely, for the variables
pumasim reads; :func:`pumasim.recording.load_recording` then asks ``loadmat`` for those
variables only (the others are skipped by their headers, which scipy checks itself).

What it accepts for those variables is what a recording holds: numeric, char and cell
arrays (MATLAB's ``save`` of a loaded recording writes the same, compressed or not).
"""
import math
import struct
import zlib

MI_INT8, MI_INT32, MI_UINT32, MI_MATRIX, MI_COMPRESSED, MI_UTF8 = 1, 5, 6, 14, 15, 16
ITEMSIZE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8,   # numeric
            16: 1, 17: 2, 18: 4}                                            # UTF-8/16/32
NUMERIC = {k for k in ITEMSIZE if k < 16}
TEXT = set(ITEMSIZE)                  # char data: a numeric code (bytes, uint16) or UTF
CELL, CHAR, OPAQUE = 1, 4, 17      # OPAQUE: MATLAB objects (string, datetime, ...)
NUMERIC_CLASSES = range(6, 16)        # mxDOUBLE .. mxUINT64
MAX_DIMS = 32
MAX_INFLATE = 1 << 31                 # bytes one compressed variable may inflate to


class MatError(ValueError):
    """The MAT-file is damaged or holds what a recording does not (the message says which)."""


class _Elements:
    """Data elements of buf[pos:end] in the byte order bo ('<' or '>')."""

    def __init__(self, buf, pos, end, bo, where):
        self.buf, self.pos, self.end, self.bo, self.where = buf, pos, end, bo, where

    def fail(self, why):
        raise MatError(f"{why} (at byte {self.pos}{self.where})")

    def tag(self, small_ok=True, into=False):
        """(type, data start, byte count) of the next element; moves past it (into: to
        its data, for a matrix inside a cell, which scipy reads on from there)."""
        if self.pos + 8 > min(self.end, len(self.buf)):
            self.fail("the file ends inside an element's tag")
        word, count = struct.unpack_from(self.bo + "II", self.buf, self.pos)
        if word >> 16:                                     # small data element
            if not small_ok or word >> 16 > 4:
                self.fail(f"a malformed small element (tag {word:#x})")
            mdtype, count, start = word & 0xFFFF, word >> 16, self.pos + 4
            self.pos += 8
            return mdtype, start, count
        start = self.pos + 8
        if start + count > (self.end if into else min(self.end, len(self.buf))):
            self.fail(f"an element of {count} bytes runs past the end")
        self.pos = start if into else start + count + (-count % 8 if word not in (MI_MATRIX, MI_COMPRESSED) else 0)
        return word, start, count

    def int32s(self, what):
        mdtype, start, count = self.tag()
        if mdtype not in (MI_INT32, MI_UINT32) or count % 4 or not 8 <= count <= 4 * MAX_DIMS:
            self.fail(f"the {what} are not 2 to {MAX_DIMS} int32 (type {mdtype}, {count} "
                      f"bytes)")
        vals = struct.unpack_from(f"{self.bo}{count // 4}i", self.buf, start)
        if any(v < 0 for v in vals):
            self.fail(f"negative {what} {vals}")
        return vals


def _matrix(el):
    """Check the body of the miMATRIX element whose tag el has just read, as scipy reads
    it: array flags, dimensions, name, then the data of a numeric, char or cell array."""
    mdtype, start, count = el.tag(small_ok=False)
    if mdtype != MI_UINT32 or count != 8:
        el.fail("the array flags are missing")
    flags = struct.unpack_from(el.bo + "I", el.buf, start)[0]
    cls, complex_ = flags & 0xFF, flags >> 11 & 1
    dims, _ = _dims_and_name(el)
    size = 1
    for d in dims:
        size *= d
    if cls in NUMERIC_CLASSES:
        for _ in range(1 + complex_):
            mdtype, _, count = el.tag()
            if mdtype not in NUMERIC or count != size * ITEMSIZE[mdtype]:
                el.fail(f"numeric data of type {mdtype} and {count} bytes for dimensions "
                        f"{dims}")
    elif cls == CHAR:
        mdtype, _, count = el.tag()
        if count and (mdtype not in TEXT or size > count) or size > max(count, 1 << 20):
            el.fail(f"text of type {mdtype} and {count} bytes for dimensions {dims}")
    elif cls == CELL:
        if size * 8 > el.end - el.pos:
            el.fail(f"a cell array of dimensions {dims} in {el.end - el.pos} bytes")
        for _ in range(size):
            mdtype, start, count = el.tag(small_ok=False, into=True)
            if mdtype != MI_MATRIX:
                el.fail(f"a cell holds type {mdtype}")
            if count:
                _matrix(el)
    else:
        el.fail(f"array class {cls} (a recording holds numeric, text and cell arrays)")


def _dims_and_name(el):
    """The dimensions and the name that follow an array's flags at el; el moves past them."""
    dims = el.int32s("dimensions")
    return dims, _name(el)


def _name(el):
    """The name (an int8 element) at el; el moves past it."""
    mdtype, s, count = el.tag()
    if mdtype not in (MI_INT8, MI_UTF8):
        el.fail(f"a variable's name has type {mdtype}")
    return bytes(el.buf[s:s + count]).decode("latin1")


def _header(el):
    """(name, dims) of the miMATRIX body at el (el is not moved). A header that does not
    read is refused: scipy reads some such headers otherwise, and then the data. A MATLAB
    object (class OPAQUE) has its name right after the flags, and no dims (None)."""
    el = _Elements(el.buf, el.pos, el.end, el.bo, el.where)
    mdtype, start, count = el.tag(small_ok=False)
    if mdtype == MI_UINT32 and count == 8 and \
            struct.unpack_from(el.bo + "I", el.buf, start)[0] & 0xFF == OPAQUE:
        return _name(el), None
    dims, name = _dims_and_name(el)
    return name, dims


def check(src, names, inflate_max=MAX_INFLATE, dims_ok=None):
    """Check the MAT-file ``src`` (its bytes, or a path) for a safe read of the variables
    in names (the others are left to scipy's own header checks, once their headers read).
    First the headers of those variables (a compressed one inflated only as far as its
    header): ``dims_ok({name: dims})`` may refuse them before anything is inflated; then
    their data, each compressed one inflated to at most inflate_max bytes. Raises MatError
    (or what dims_ok raises) naming what is wrong."""
    if isinstance(src, (bytes, bytearray, memoryview)):
        buf = bytes(src)
    else:
        with open(src, "rb") as fh:
            buf = fh.read()
    if len(buf) < 128:
        raise MatError(f"{len(buf)} bytes: shorter than a MAT-file's header")
    if buf[126:128] not in (b"IM", b"MI"):
        raise MatError("not a MAT-file of level 5 (no byte-order mark in its header)")
    bo = "<" if buf[126:128] == b"IM" else ">"
    ours = []                               # (start, count, compressed, name, dims)
    top = _Elements(buf, 128, len(buf), bo, "")
    while top.pos < top.end:
        mdtype, start, count = top.tag(small_ok=False)
        if mdtype == MI_COMPRESSED:
            where = f" of the variable compressed at byte {start}"
            inner = _variable(_inflate(buf[start:start + count], 1 << 16, False, where), bo,
                              where, prefix=True)
        elif mdtype == MI_MATRIX:
            inner = _Elements(buf, start, start + count, bo, "")
        else:
            top.fail(f"a variable of type {mdtype} (MAT-files hold arrays)")
        if inner.end > inner.pos:
            name, dims = _header(inner)
            if name in names and dims is None:
                top.fail(f"the variable {name!r} is a MATLAB object, not an array")
            if name in names:
                ours.append((start, count, mdtype == MI_COMPRESSED, name, dims))
    if dims_ok is not None:
        dims_ok({name: dims for *_, name, dims in ours})
    for start, count, compressed, _, _ in ours:
        if compressed:
            where = f" of the variable compressed at byte {start}"
            _matrix(_variable(_inflate(buf[start:start + count], inflate_max, True, where),
                              bo, where))
        else:
            _matrix(_Elements(buf, start, start + count, bo, ""))


def _variable(body, bo, where, prefix=False):
    """The elements of an inflated variable's miMATRIX body (``prefix``: only its first
    bytes were inflated, enough for its header)."""
    inner = _Elements(body, 0, math.inf if prefix else len(body), bo, where)
    mdtype, bstart, bcount = inner.tag(small_ok=False, into=True)
    if mdtype != MI_MATRIX:
        inner.fail(f"a variable of type {mdtype} (MAT-files hold arrays)")
    inner.end = min(bstart + bcount, len(body)) if prefix else bstart + bcount
    return inner


def _inflate(data, most, whole, where):
    """data inflated (zlib) to at most ``most`` bytes; ``whole``: refused when it holds
    more (else the first ``most`` bytes: a variable's header)."""
    z = zlib.decompressobj()
    try:
        out = z.decompress(data, most)
    except zlib.error as e:
        raise MatError(f"a compressed variable is damaged ({e}){where}") from None
    if whole and z.unconsumed_tail:
        raise MatError(f"a compressed variable inflates past {most} bytes{where}")
    return out
