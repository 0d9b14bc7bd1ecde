"""The per-vertex attributes regrid writes: one table for the MeshSet code, the PLY reader and writer.

Each name is a custom per-vertex scalar attribute of a MeshSet layer (pymeshlab
stores doubles) and a PLY vertex property of the given type, written in this
order after ``x, y, z``, normals, colours and ``quality``.
"""

#: name -> PLY property type (numpy dtype string).
VERTEX_ATTRIBUTES = {
    "label": "i4",        # element label, 0 unstructured (also vertex quality)
    "grid": "i4",         # grid index, -1 none
    "u": "f4",            # flattened coordinates, NaN where not flattened
    "v": "f4",
    "descriptor": "f4",   # detail descriptor
    "corr": "i4",         # structural correspondence: target vertex, -1 invalid
    "filled": "f4",       # scan completion: 1 on filled vertices
}

#: The names, in table order.
ATTRIBUTES = tuple(VERTEX_ATTRIBUTES)
