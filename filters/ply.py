"""PLY files with numpy: a header parser, whole-element reads and writes, no per-row Python loop.

plyfile reads and writes list properties (the faces) one row at a time in
Python, about half a second each way for a 50K-vertex mesh; here every
element is one structured numpy array. A list property must have the same
length in every row (triangles, or any other fixed polygon size); a file
with mixed polygon sizes raises :class:`VariableListLength` (as does a
truncated element with lists: its row size is not known), and :mod:`.io`
then reads it with plyfile. Binary (both byte orders) and ASCII
files are read; binary little-endian and ASCII files are written, byte for
byte as plyfile writes them.
"""

import numpy as np

__all__ = ["PlyError", "VariableListLength", "read", "write"]

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
#: The names plyfile writes for each numpy type.
_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint",
          "f4": "float", "f8": "double"}
_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


class PlyError(ValueError):
    """A malformed or truncated PLY file (the message says what and where)."""


class VariableListLength(PlyError):
    """A list property whose length differs between rows (e.g. triangles mixed with quads)."""


def _parse_header(data):
    """``(format, elements, comments, data offset)``; elements are ``(name, count, props)``,
    a prop ``(name, type)`` or ``(name, count type, value type)``."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise PlyError("not a PLY file (no 'ply' magic or no 'end_header').")
    stop = data.find(b"\n", end)
    if stop < 0:
        raise PlyError("header not terminated by a newline.")
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements, comments = None, [], []
    for number, line in enumerate(lines[1:], start=2):
        words = line.split()
        if not words or words[0] in ("obj_info",):
            continue
        try:
            if words[0] == "comment":
                comments.append(line.strip()[len("comment"):].strip())
            elif words[0] == "format":
                fmt = words[1]
                if fmt not in _FORMATS:
                    raise PlyError(f"header line {number}: unknown format {fmt!r}.")
            elif words[0] == "element":
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property" and words[1] == "list":
                elements[-1][2].append((words[4], _TYPES[words[2]], _TYPES[words[3]]))
            elif words[0] == "property":
                elements[-1][2].append((words[2], _TYPES[words[1]]))
            else:
                raise PlyError(f"header line {number}: cannot parse {line.strip()!r}.")
        except (IndexError, KeyError, ValueError) as exc:
            if isinstance(exc, PlyError):
                raise
            raise PlyError(f"header line {number}: cannot parse {line.strip()!r}.") from None
    if fmt is None:
        raise PlyError("header has no 'format' line.")
    return fmt, elements, comments, stop + 1


def read(path):
    """Read a PLY file: ``(elements, comments, text)``.

    ``elements`` maps each element name to a dict property -> array (a list
    property is an (count, k) array); ``text`` is True for an ASCII file.

    Raises
    ------
    PlyError
        Malformed header, unknown type, truncated or malformed data.
    VariableListLength
        A list property of varying length (read such files with plyfile).
    """
    with open(path, "rb") as fh:
        data = fh.read()
    fmt, elements, comments, offset = _parse_header(data)
    order = _FORMATS[fmt]
    reader = _read_text if order is None else _read_binary
    return reader(data, offset, elements, order), comments, order is None


def _row_dtype(props, lengths, order):
    fields = []
    for p in props:
        if len(p) == 3:
            fields.append((p[0] + " count", order + p[1]))
            fields.append((p[0], order + p[2], (lengths[p[0]],)))
        else:
            fields.append((p[0], order + p[1]))
    return np.dtype(fields)


def _check_lengths(name, props, rows, lengths):
    for p in props:
        if len(p) == 3 and np.any(rows[p[0] + " count"] != lengths[p[0]]):
            raise VariableListLength(f"element {name!r}: list {p[0]!r} does not have {lengths[p[0]]} "
                                     "entries in every row.")


def _read_binary(data, offset, elements, order):
    out = {}
    for name, count, props in elements:
        lengths = {}
        if count:
            # The list lengths of the first row fix the row layout; every row is checked against them.
            at = offset
            for p in props:
                if len(p) == 3:
                    if at + np.dtype(p[1]).itemsize > len(data):
                        raise PlyError(f"element {name!r}: file ends in its first row (truncated).")
                    lengths[p[0]] = int(np.frombuffer(data, order + p[1], 1, at)[0])
                    at += np.dtype(p[1]).itemsize + lengths[p[0]] * np.dtype(p[2]).itemsize
                else:
                    at += np.dtype(p[1]).itemsize
        lengths = {p[0]: lengths.get(p[0], 0) for p in props if len(p) == 3}
        dtype = _row_dtype(props, lengths, order)
        if offset + count * dtype.itemsize > len(data):
            if lengths:
                raise VariableListLength(f"element {name!r}: rows of the first row's size do not fit.")
            raise PlyError(f"element {name!r}: {count} rows of {dtype.itemsize} bytes do not fit in the "
                           f"{len(data) - offset} bytes left (truncated).")
        rows = np.frombuffer(data, dtype, count, offset)
        _check_lengths(name, props, rows, lengths)
        out[name] = {p[0]: rows[p[0]].astype(p[-1], copy=True) for p in props}
        offset += count * dtype.itemsize
    return out


def _read_text(data, offset, elements, order):
    tokens = data[offset:].split()
    out, at = {}, 0
    for name, count, props in elements:
        lengths, width = {}, 0
        for p in props:
            if len(p) == 3:
                if count and at + width >= len(tokens):
                    raise PlyError(f"element {name!r}: file ends in its first row (truncated).")
                lengths[p[0]] = int(float(tokens[at + width])) if count else 0
                width += 1 + lengths[p[0]]
            else:
                width += 1
        if at + count * width > len(tokens):
            if lengths:
                raise VariableListLength(f"element {name!r}: rows of the first row's size do not fit.")
            raise PlyError(f"element {name!r}: {count} rows of {width} values do not fit in the "
                           f"{len(tokens) - at} values left (truncated).")
        try:
            values = np.array(tokens[at:at + count * width], dtype=np.float64).reshape(count, width)
        except ValueError as exc:
            raise PlyError(f"element {name!r}: malformed value ({exc}).") from None
        at += count * width
        column, columns = 0, {}
        for p in props:
            if len(p) == 3:
                columns[p[0] + " count"] = values[:, column]
                columns[p[0]] = values[:, column + 1:column + 1 + lengths[p[0]]]
                column += 1 + lengths[p[0]]
            else:
                columns[p[0]] = values[:, column]
                column += 1
        _check_lengths(name, props, columns, lengths)
        out[name] = {p[0]: columns[p[0]].astype(p[-1]) for p in props}
    return out


def write(path, elements, *, text=False, comments=()):
    """Write ``elements`` (a list of ``(name, structured array)``) as a PLY file.

    A field with a sub-array shape ``(k,)`` is written as a list property
    (count type ``uchar``, the field's value type). The bytes are those
    plyfile writes for the same data: binary little-endian, or ASCII with
    ``%.18g`` for every value.
    """
    lines = ["ply", "format " + ("ascii" if text else "binary_little_endian") + " 1.0"]
    lines += ["comment " + c for c in comments]
    blocks = []
    for name, rows in elements:
        lines.append(f"element {name} {len(rows)}")
        fields, columns = [], []
        for field in rows.dtype.names:
            base, shape = rows.dtype[field].base, rows.dtype[field].shape
            value = _NAMES[base.str[1:]]
            if shape:
                lines.append(f"property list uchar {value} {field}")
                fields += [(field + " count", "u1"), (field, "<" + base.str[1:], shape)]
                columns += [np.full((len(rows), 1), shape[0], np.float64), rows[field].reshape(len(rows), shape[0])]
            else:
                lines.append(f"property {value} {field}")
                fields.append((field, "<" + base.str[1:]))
                columns.append(rows[field].reshape(len(rows), 1))
        if text:
            blocks.append(np.hstack([np.asarray(c, dtype=np.float64) for c in columns]))
        else:
            packed = np.empty(len(rows), dtype=fields)
            for field in rows.dtype.names:
                if rows.dtype[field].shape:
                    packed[field + " count"] = rows.dtype[field].shape[0]
                packed[field] = rows[field]
            blocks.append(packed)
    lines.append("end_header")
    with open(path, "wb") as fh:
        fh.write(("\n".join(lines) + "\n").encode("ascii"))
        for block in blocks:
            if text:
                np.savetxt(fh, block, "%.18g", newline="\n")
            else:
                fh.write(block.tobytes())
