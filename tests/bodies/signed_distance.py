"""Signed distances from points to a closed mesh, by trimesh (an
independent reader and distance code): the check behind twill's contact
tests.

Usage: python3 signed_distance.py MESH.obj POINTS.txt
POINTS.txt holds one "x y z" per line, metres. Prints one JSON object:
{"points": N, "deepest_m": D, "watertight": bool}, where D is the deepest
point inside the mesh in metres (0 when every point is outside); trimesh
reports inside points with positive distance.
"""
import json
import sys

import numpy as np
import trimesh

mesh = trimesh.load(sys.argv[1], force="mesh", process=False)
points = np.loadtxt(sys.argv[2], ndmin=2)
inside = trimesh.proximity.signed_distance(mesh, points)
print(json.dumps({
    "points": int(len(points)),
    "deepest_m": float(max(0.0, inside.max())),
    "watertight": bool(mesh.is_watertight),
}))
