"""Load .obj files with trimesh (a real OBJ reader) and print what it found.

Usage: python3 check_obj.py FILE.obj [...]; prints one JSON object per file.
"""
import json
import sys

import trimesh

for path in sys.argv[1:]:
    scene_or_mesh = trimesh.load(path, force=None, process=False)
    meshes = list(scene_or_mesh.geometry.values()) if isinstance(scene_or_mesh, trimesh.Scene) else [scene_or_mesh]
    faces = sum(len(m.faces) for m in meshes if hasattr(m, "faces"))
    vertices = sum(len(m.vertices) for m in meshes)
    print(json.dumps({"path": path, "faces": faces, "vertices": vertices, "kinds": sorted(type(m).__name__ for m in meshes)}))
