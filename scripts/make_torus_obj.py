#!/usr/bin/python3
"""Write a closed, outward-oriented triangulated torus as OBJ (y is the axis).

usage: make_torus_obj.py MAJOR_RADIUS MINOR_RADIUS SEGMENTS_AROUND SEGMENTS_TUBE > torus.obj
configs/geometry/torus.obj was made with: make_torus_obj.py 0.25 0.08 64 24
"""
import math
import sys

R, r, nu, nv = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
print(f"# torus R={R} r={r} segments {nu}x{nv}, axis +y, made by scripts/make_torus_obj.py")
for i in range(nu):
    u = 2 * math.pi * i / nu
    for j in range(nv):
        v = 2 * math.pi * j / nv
        d = R + r * math.cos(v)
        print(f"v {d * math.cos(u):.6f} {r * math.sin(v):.6f} {d * math.sin(u):.6f}")
def idx(i, j):
    return (i % nu) * nv + (j % nv) + 1
for i in range(nu):
    for j in range(nv):
        a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
        # counter-clockwise seen from outside
        print(f"f {a} {d} {c}")
        print(f"f {a} {c} {b}")
