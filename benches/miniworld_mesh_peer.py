#!/usr/bin/env python3
"""navrl's mesh worlds beside MiniWorld drawing the same triangles, on the same pinned core.

The world is a generated pillar hall (`examples/mesh_worlds`: 20,172 triangles in hall20k,
199,692 in hall200k). navrl flies it with `examples/sim_rate` (paper preset, physics + render +
reward, random actions, one drone). MiniWorld gets the same hall's triangles as one static
OBJ mesh entity (read from navrl's .glb, y-up as both use) in a room of the hall's size and
steps a random agent with RGB observations of the same size (software OpenGL through EGL).
Rounds alternate; medians and ratios at the end.

    python3 -m venv /tmp/mwvenv && /tmp/mwvenv/bin/pip install miniworld
    cargo build --release --example sim_rate --example mesh_worlds
    target/release/examples/mesh_worlds target/mesh-worlds
    /tmp/mwvenv/bin/python benches/miniworld_mesh_peer.py [--world hall20k] [--rounds 5]
"""

import argparse
import json
import os
import struct
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from vizdoom_peer import alternate, random_steps_per_s  # noqa: E402


def glb_triangles(path: str):
    """The positions of every primitive of a navrl-written .glb (non-indexed float VEC3)."""
    data = open(path, "rb").read()
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + json_len])
    bin_start = 20 + json_len + 8
    tris = []
    for prim in doc["meshes"][0]["primitives"]:
        acc = doc["accessors"][prim["attributes"]["POSITION"]]
        view = doc["bufferViews"][acc["bufferView"]]
        off = bin_start + view.get("byteOffset", 0)
        flat = struct.unpack_from(f"<{acc['count'] * 3}f", data, off)
        tris += [flat[i : i + 9] for i in range(0, len(flat), 9)]
    return tris


def write_obj(tris, path: str) -> None:
    """MiniWorld's OBJ reader wants `f v//n` faces with normals."""
    with open(path, "w") as f:
        for k, t in enumerate(tris):
            a, b, c = t[0:3], t[3:6], t[6:9]
            u = [b[i] - a[i] for i in range(3)]
            v = [c[i] - a[i] for i in range(3)]
            n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
            f.write(f"v {a[0]} {a[1]} {a[2]}\nv {b[0]} {b[1]} {b[2]}\nv {c[0]} {c[1]} {c[2]}\n")
            f.write(f"vn {n[0]} {n[1]} {n[2]}\n")
            i = 3 * k + 1
            f.write(f"f {i}//{k + 1} {i + 1}//{k + 1} {i + 2}//{k + 1}\n")


def miniworld_child(glb: str, size: int, seconds: float) -> None:
    import pyglet

    pyglet.options["headless"] = True
    import gymnasium as gym  # noqa: F401
    from miniworld.entity import MeshEnt
    from miniworld.miniworld import MiniWorldEnv

    tris = glb_triangles(glb)
    xs = [t[i] for t in tris for i in (0, 3, 6)]
    zs = [t[i] for t in tris for i in (2, 5, 8)]
    w, d = max(xs) - min(xs), max(zs) - min(zs)
    obj = os.path.join(tempfile.mkdtemp(), "hall.obj")
    write_obj(tris, obj)

    class Hall(MiniWorldEnv):
        def _gen_world(self):
            self.add_rect_room(min_x=0, max_x=w, min_z=0, max_z=d)
            self.place_entity(MeshEnt(obj, height=3.0), pos=[w / 2, 0, d / 2], dir=0)
            # Inside the hall's mesh entity (its bounding radius covers the hall): the agent
            # stays put, and every step still draws the whole scene.
            self.place_entity(self.agent, pos=[1.0, 0, 2.86], dir=0)

    env = Hall(obs_width=size, obs_height=size, max_episode_steps=10**9)
    rate = random_steps_per_s(env, seconds)
    print(f"env_steps_per_s={rate:.0f} triangles={len(tris)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="hall20k")
    ap.add_argument("--worlds", default="target/mesh-worlds")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--core", default="1")
    ap.add_argument("--navrl", default="target/release/examples/sim_rate")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args()
    glb = os.path.join(a.worlds, a.world + ".glb")
    if a.child:
        return miniworld_child(glb, a.child, a.seconds)
    env = os.path.join(a.worlds, a.world + ".toml")
    me = [sys.executable, os.path.abspath(__file__), "--world", a.world, "--worlds", a.worlds]
    me += ["--seconds", str(a.seconds), "--child"]
    cases = {}
    for size in (64, 227):
        cases[f"navrl {a.world} {size}x{size}, 1 core"] = (
            [a.navrl, str(size), "1", "cpu", str(a.seconds), env],
            a.core,
        )
        cases[f"miniworld {a.world} {size}x{size}, 1 core"] = (me + [str(size)], a.core)
    med = alternate(cases, a.rounds, a.seconds)
    for size in (64, 227):
        n = med.get(f"navrl {a.world} {size}x{size}, 1 core")
        m = med.get(f"miniworld {a.world} {size}x{size}, 1 core")
        if n and m:
            print(f"navrl / miniworld, {a.world} at {size} px, one pinned core: {n / m:.2f}x")


if __name__ == "__main__":
    main()
