#!/usr/bin/env python3
"""Writes the hand-made seed corpus tests/fuzz/corpus/<target>/ (issue 10): small valid files of
every format variant and one file per kind of defect the readers must refuse. Re-run after
changing it; libFuzzer adds what it finds to the same folders (keep them small: `-merge=1`)."""
import json
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
CORPUS = os.path.join(HERE, "corpus")

BOX_V = [(x, y, z) for z in (0.0, 1.0) for y in (0.0, 1.0) for x in (0.0, 1.0)]
BOX_T = [(0, 2, 3), (0, 3, 1), (4, 5, 7), (4, 7, 6), (0, 1, 5), (0, 5, 4),
         (2, 6, 7), (2, 7, 3), (0, 4, 6), (0, 6, 2), (1, 3, 7), (1, 7, 5)]


def put(target, name, data):
    os.makedirs(os.path.join(CORPUS, target), exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(os.path.join(CORPUS, target, name), mode) as f:
        f.write(data)


def stl_binary(tris, header=b"orthosim seed", count=None):
    out = header.ljust(80, b" ")[:80] + struct.pack("<I", len(tris) if count is None else count)
    for t in tris:
        out += struct.pack("<3f", 0, 0, 0)
        for v in t:
            out += struct.pack("<3f", *BOX_V[v])
        out += b"\0\0"
    return out


def stl_ascii(tris):
    s = "solid seed\n"
    for t in tris:
        s += " facet normal 0 0 0\n  outer loop\n"
        for v in t:
            s += "   vertex %g %g %g\n" % BOX_V[v]
        s += "  endloop\n endfacet\n"
    return s + "endsolid seed\n"


# STL
put("stl", "box_binary.stl", stl_binary(BOX_T))
put("stl", "box_binary_solid_header.stl", stl_binary(BOX_T, header=b"solid but binary"))
put("stl", "box_ascii.stl", stl_ascii(BOX_T))
put("stl", "count_disagrees.stl", stl_binary(BOX_T, count=13))
put("stl", "count_2pow32m1.stl", stl_binary([], count=0xFFFFFFFF))
put("stl", "malformed_vertex.stl", "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0\n")
put("stl", "nan.stl", stl_ascii(BOX_T[:1]).replace("vertex 0 0 0", "vertex nan 0 0"))
put("stl", "truncated_ascii.stl", stl_ascii(BOX_T)[:200])

# OBJ
obj_box = "".join("v %g %g %g\n" % v for v in BOX_V) + "".join("f %d %d %d\n" % (a + 1, b + 1, c + 1) for a, b, c in BOX_T)
put("obj", "box.obj", obj_box)
put("obj", "quad_negative.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3//1 4\nf -1 -2 -3\n")
put("obj", "index_out_of_range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n")
put("obj", "zero_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n")
put("obj", "huge_denormal.obj", "v 1e30 0 0\nv 0 1e30 0\nv 0 0 1e30\nv 1e-310 0 0\nf 1 2 3\nf 1 3 2\nf 4 1 2\n")

# PLY
ply_head = "ply\nformat {fmt} 1.0\ncomment seed\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\n" \
           "element face {nf}\nproperty list uchar int vertex_indices\nend_header\n"
put("ply", "box_ascii.ply", ply_head.format(fmt="ascii", nv=8, nf=12) + "".join("%g %g %g\n" % v for v in BOX_V)
    + "".join("3 %d %d %d\n" % t for t in BOX_T))
binary = ply_head.format(fmt="binary_little_endian", nv=8, nf=12).encode()
binary += b"".join(struct.pack("<3f", *v) for v in BOX_V) + b"".join(struct.pack("<B3i", 3, *t) for t in BOX_T)
put("ply", "box_binary.ply", binary)
put("ply", "unsupported_type.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty int128 x\nend_header\n")
put("ply", "more_elements_than_data.ply", ply_head.format(fmt="binary_little_endian", nv=1 << 40, nf=1).encode() + b"0123")
put("ply", "big_endian.ply", ply_head.format(fmt="binary_big_endian", nv=3, nf=1))
put("ply", "extra_element_double.ply",
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\n"
    "element face 1\nproperty uchar flags\nproperty list uint short vertex_indices\nelement edge 1\nproperty int a\n"
    "end_header\n0 0 0 9\n1 0 0 9\n0 1 0 9\n7 3 0 1 2\n5\n")

# VTP
with open(os.path.join(HERE, "..", "mesh", "data", "octahedron_opensim_m.vtp")) as f:
    put("vtp", "octahedron_opensim_m.vtp", f.read())
vtp = ('<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1">\n<PolyData>\n<Piece NumberOfPoints="{n}" NumberOfPolys="1">\n'
       '<Points>\n<DataArray type="Float32" NumberOfComponents="3" format="{fmt}">{pts}</DataArray>\n</Points>\n'
       '<Polys>\n<DataArray type="Int32" Name="connectivity" format="ascii">{conn}</DataArray>\n'
       '<DataArray type="Int32" Name="offsets" format="ascii">{off}</DataArray>\n</Polys>\n</Piece>\n</PolyData>\n</VTKFile>\n')
put("vtp", "quad.vtp", vtp.format(n=4, fmt="ascii", pts="0 0 0 1 0 0 1 1 0 0 1 0", conn="0 1 2 3", off="4"))
put("vtp", "mismatched_points.vtp", vtp.format(n=5, fmt="ascii", pts="0 0 0 1 0 0 1 1 0 0 1 0", conn="0 1 2 3", off="4"))
put("vtp", "offsets_past_end.vtp", vtp.format(n=4, fmt="ascii", pts="0 0 0 1 0 0 1 1 0 0 1 0", conn="0 1 2 3", off="9"))
put("vtp", "binary_array.vtp", vtp.format(n=4, fmt="binary", pts="AAAAAAAA", conn="0 1 2 3", off="4"))
put("vtp", "no_polys.vtp", '<VTKFile type="PolyData"><PolyData><Piece NumberOfPoints="0"></Piece></PolyData></VTKFile>')

# Landmarks: Slicer markups JSON
def markups(points, system="LPS"):
    return json.dumps({"markups": [{"type": "Fiducial", "coordinateSystem": system, "controlPoints": points}]}, indent=1)


put("markups", "lps.mrk.json", markups([{"label": "ASIS_L", "position": [1.5, 2, 3]}, {"label": "HC", "position": [0, -1e30, 5e-324]}]))
put("markups", "ras.mrk.json", markups([{"label": "FHC", "position": [10, 20, 30]}], "RAS"))
put("markups", "missing_label.mrk.json", markups([{"position": [1, 2, 3]}]))
put("markups", "duplicate_label.mrk.json", markups([{"label": "HC", "position": [1, 2, 3]}, {"label": "HC", "position": [1, 2, 3]}]))
put("markups", "nan_position.mrk.json", '{"markups":[{"controlPoints":[{"label":"HC","position":[NaN,0,0]}]}]}')
put("markups", "not_json.mrk.json", '{"markups": [')

# Landmarks: CSV
put("landmarks_csv", "with_header.csv", "name,x,y,z\nASIS_L,1,2,3\n\"ASIS_R\", -1.5e2 ,2,3\n# comment\n")
put("landmarks_csv", "bad_number.csv", "HC,1,two,3\n")
put("landmarks_csv", "wrong_fields.csv", "HC,1,2\n")
put("landmarks_csv", "nan.csv", "HC,nan,0,0\n")

# Pose (4x4 JSON or a 16-number CSV row)
put("pose", "nested.json", json.dumps([[1, 0, 0, 10], [0, 1, 0, 20], [0, 0, 1, 30], [0, 0, 0, 1]]))
put("pose", "flat_object.json", json.dumps({"matrix": [0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}))
put("pose", "row.csv", "1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n")
put("pose", "not_rigid.json", json.dumps([[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]))
