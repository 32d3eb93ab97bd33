#!/usr/bin/env python3
"""Peer-renderer benchmark: renders one scene JSON with pyrender (OSMesa) and Mitsuba 3 and times it.

The Rust bench binary writes SCENE.json and runs this script (set up by scripts/setup_peers.sh), then
compares its own timings with the JSON this script writes. Each renderer runs in its own worker
subprocess, so an import error, an LLVM abort or a segfault becomes {"ok": false, "error": ...}.

Conventions (see scripts/README.md): R, t map object to camera in OpenCV axes (x right, y down,
z forward); light positions are in that camera frame; pixel (i, j) covers [i, i+1) x [j, j+1) with the
projection u = fx X/Z + cx. Depth is z along the optical axis, 0 for background.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

RENDERERS = ("pyrender", "mitsuba_llvm", "mitsuba_scalar")
MITSUBA_VARIANTS = {"mitsuba_llvm": "llvm_ad_rgb", "mitsuba_scalar": "scalar_rgb"}
DEPTH_SCALE = 1e-4  # saved 16-bit depth PNGs: z = value * DEPTH_SCALE (same as the shard format)
CV_TO_GL = ((1, 0, 0, 0), (0, -1, 0, 0), (0, 0, -1, 0), (0, 0, 0, 1))  # OpenCV camera -> OpenGL camera
CV_TO_MITSUBA = ((-1, 0, 0, 0), (0, -1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))  # Mitsuba: x left, y up


class SceneError(ValueError):
    """Malformed scene JSON; the message names the file and the field."""


# --------------------------------------------------------------------------- scene parsing


def _numbers(src, field, value, shape):
    """Checks that `value` is a nested list of finite numbers of `shape` and returns it as floats."""
    import numpy as np

    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise SceneError(f"{src}: {field}: expected numbers of shape {shape}: {e}") from None
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise SceneError(f"{src}: {field}: expected finite numbers of shape {shape}, got {value!r}")
    return arr


def _scalar(src, obj, field, default=None, lo=-math.inf, hi=math.inf):
    value = obj.get(field, default)
    if value is None:
        raise SceneError(f"{src}: missing field {field!r}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
        raise SceneError(f"{src}: {field}: expected a number in [{lo}, {hi}], got {value!r}")
    return float(value)


def _parse_light(src, field, light):
    return {
        "position": _numbers(src, f"{field}.position", light.get("position"), (3,)),
        "color": _numbers(src, f"{field}.color", light.get("color"), (3,)),
        "intensity": _scalar(src, light, "intensity", lo=0.0),
    }


def _parse_view(src, i, view):
    import numpy as np

    rot = _numbers(src, f"views[{i}].R", view.get("R"), (3, 3))
    if np.abs(rot @ rot.T - np.eye(3)).max() > 1e-3 or np.linalg.det(rot) < 0:
        raise SceneError(f"{src}: views[{i}].R: not a rotation matrix")
    lights = view.get("lights")
    if not isinstance(lights, list) or not lights:
        raise SceneError(f"{src}: views[{i}].lights: expected a non-empty list")
    return {
        "R": rot,
        "t": _numbers(src, f"views[{i}].t", view.get("t"), (3,)),
        "lights": [_parse_light(src, f"views[{i}].lights[{j}]", li) for j, li in enumerate(lights)],
        "ambient": _scalar(src, view, "ambient", default=0.0, lo=0.0),
    }


def _resolve_mesh(src, value):
    if not isinstance(value, str) or not value:
        raise SceneError(f"{src}: mesh: expected a path string")
    for candidate in (Path(value), Path(src).parent / value):
        if candidate.is_file():
            return str(candidate.resolve())
    raise SceneError(f"{src}: mesh: file not found: {value}")


def load_scene(path):
    """Reads and validates SCENE.json; raises SceneError naming the file and field on bad input."""
    src = str(path)
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise SceneError(f"{src}: cannot read scene JSON: {e}") from None
    if not isinstance(raw, dict):
        raise SceneError(f"{src}: expected a JSON object")
    views = raw.get("views")
    if not isinstance(views, list) or not views:
        raise SceneError(f"{src}: views: expected a non-empty list")
    spp = raw.get("spp", 1)
    if isinstance(spp, bool) or not isinstance(spp, int) or spp < 1:
        raise SceneError(f"{src}: spp: expected a positive integer, got {spp!r}")
    scene = {
        "mesh": _resolve_mesh(src, raw.get("mesh")),
        "width": int(_scalar(src, raw, "width", lo=1, hi=16384)),
        "height": int(_scalar(src, raw, "height", lo=1, hi=16384)),
        "K": _numbers(src, "K", raw.get("K"), (3, 3)),
        "views": [_parse_view(src, i, v) for i, v in enumerate(views)],
        "base_color": _numbers(src, "base_color", raw.get("base_color", [0.8, 0.8, 0.8]), (3,)),
        "alpha": _scalar(src, raw, "roughness_alpha", default=0.3, lo=1e-4, hi=1.0),
        "metalness": _scalar(src, raw, "metalness", default=0.0, lo=0.0, hi=1.0),
        "spp": spp,
        "normalize_diameter": raw.get("normalize_diameter"),
        "znear": _scalar(src, raw, "znear", default=0.01, lo=1e-6),
        "zfar": _scalar(src, raw, "zfar", default=100.0, lo=1e-3),
    }
    if scene["normalize_diameter"] is not None:
        scene["normalize_diameter"] = _scalar(src, raw, "normalize_diameter", lo=1e-9)
    return scene


def load_mesh(scene):
    """Loads the mesh once as arrays (positions, faces, vertex normals) shared by every peer.

    With `normalize_diameter` set it recentres on the bbox centre and scales so that
    2 * max |v - centre| equals it (the original `rendering.load_object`, as TriMesh::normalize).
    """
    import numpy as np
    import trimesh

    mesh = trimesh.load(scene["mesh"], force="mesh", process=False)
    if len(mesh.faces) == 0:
        raise SceneError(f"{scene['mesh']}: mesh has no triangles")
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
    if scene["normalize_diameter"] is not None:
        centre = (verts.min(0) + verts.max(0)) / 2
        scale = scene["normalize_diameter"] / (2 * np.linalg.norm(verts - centre, axis=1).max())
        verts = (verts - centre) * scale
    return verts, np.asarray(mesh.faces, dtype=np.int64), normals


def pose_matrix(view):
    """4x4 object-to-camera (OpenCV) matrix [R | t]."""
    import numpy as np

    m = np.eye(4)
    m[:3, :3], m[:3, 3] = view["R"], view["t"]
    return m


# --------------------------------------------------------------------------- peers


class PyrenderPeer:
    """pyrender on OSMesa, as the original LatentFusion pipeline renders (PBR, no shadows).

    World frame = OpenCV camera frame: the camera sits at the origin (OpenGL axes: y and z flipped),
    the mesh node is re-posed to [R | t] per view and the light nodes are re-posed/re-coloured.
    """

    update = "mesh node set_pose + light nodes re-posed (pool grows/shrinks with the light count)"

    def __init__(self, scene, mesh, threads):
        os.environ["LP_NUM_THREADS"] = str(threads)  # llvmpipe reads it when the OSMesa context is made
        import numpy as np
        import pyrender
        import trimesh

        self.np, self.pr, self.scene = np, pyrender, scene
        max_lights = max(len(v["lights"]) for v in scene["views"])
        # Stock pyrender shades only the 4 nearest point lights (constants.MAX_N_LIGHTS = 4); raise it so
        # every light is shaded, as in the other peers.
        pyrender.renderer.MAX_N_LIGHTS = max(pyrender.renderer.MAX_N_LIGHTS, max_lights)
        verts, faces, normals = mesh
        tm = trimesh.Trimesh(verts, faces, vertex_normals=normals, process=False)
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[*scene["base_color"], 1.0],
            metallicFactor=scene["metalness"],
            roughnessFactor=math.sqrt(scene["alpha"]),  # pyrender's GGX uses alpha = roughness^2
        )
        self.prs = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0])
        self.mesh_node = self.prs.add(pyrender.Mesh.from_trimesh(tm, material=material, smooth=True))
        fx, fy, cx, cy = scene["K"][0, 0], scene["K"][1, 1], scene["K"][0, 2], scene["K"][1, 2]
        cam = pyrender.IntrinsicsCamera(fx, fy, cx, cy, znear=scene["znear"], zfar=scene["zfar"])
        self.prs.add(cam, pose=np.array(CV_TO_GL, dtype=np.float64))
        self.light_nodes = []
        self.renderer = pyrender.OffscreenRenderer(scene["width"], scene["height"])
        self.flags = pyrender.RenderFlags.RGBA | pyrender.RenderFlags.SKIP_CULL_FACES
        self.version = f"pyrender {pyrender.__version__}, {self._gl_renderer()}"

    @staticmethod
    def _gl_renderer():
        from OpenGL import GL

        try:
            return GL.glGetString(GL.GL_RENDERER).decode()
        except Exception as e:  # noqa: BLE001 - only informative
            return f"GL_RENDERER unavailable ({e})"

    def _set_lights(self, lights):
        while len(self.light_nodes) > len(lights):
            self.prs.remove_node(self.light_nodes.pop())
        while len(self.light_nodes) < len(lights):
            self.light_nodes.append(self.prs.add(self.pr.PointLight(color=[1.0, 1.0, 1.0], intensity=1.0)))
        for node, light in zip(self.light_nodes, lights):
            node.light.color, node.light.intensity = light["color"], light["intensity"]
            pose = self.np.eye(4)
            pose[:3, 3] = light["position"]
            self.prs.set_pose(node, pose)

    def render(self, view, index):
        """Returns (colour uint8 sRGB HxWx3, z-depth HxW, mask HxW bool)."""
        self.prs.set_pose(self.mesh_node, pose_matrix(view))
        self._set_lights(view["lights"])
        self.prs.ambient_light = self.np.full(3, view["ambient"])
        color, depth = self.renderer.render(self.prs, flags=self.flags)
        return color[..., :3], depth, depth > 0

    def depth(self, view, index, last):
        return last[1]


class MitsubaPeer:
    """Mitsuba 3 `direct` integrator, one scene per distinct light count, updated per view.

    The object stays at the world origin (its BVH is built once); each view moves the sensor to
    inv([R | t]) and the point emitters to inv([R | t]) @ p through mi.traverse. `emitter_samples` =
    light count and `bsdf_samples` = 0, so each sample traces one camera ray and L shadow rays
    (emitters are picked at random with replacement, not each exactly once).
    """

    update = "mi.traverse: sensor.to_world, light_i.position, light_i.intensity.value (no rebuild)"

    def __init__(self, scene, mesh, threads, variant):
        import drjit as dr
        import mitsuba as mi
        import numpy as np

        mi.set_variant(variant)
        dr.set_thread_count(threads)
        self.mi, self.np, self.scene = mi, np, scene
        self._tmp = tempfile.TemporaryDirectory(prefix="bench_peers_")
        shape = self._load_shape(mesh)
        counts = sorted({len(v["lights"]) for v in scene["views"]})
        self.scenes = {n: self._build(shape, n) for n in counts}
        self.params = {n: mi.traverse(s) for n, s in self.scenes.items()}
        self.aov = mi.load_dict({"type": "aov", "aovs": "dd.y:depth"})
        self.version = f"mitsuba {mi.__version__} ({variant}), drjit {dr.__version__}"
        if variant.startswith("llvm"):
            self.version += ", LLVM " + ".".join(map(str, dr.detail.llvm_version()))

    def _load_shape(self, mesh):
        import trimesh

        verts, faces, normals = mesh
        path = os.path.join(self._tmp.name, "mesh.ply")
        tm = trimesh.Trimesh(verts, faces, vertex_normals=normals, process=False)
        Path(path).write_bytes(trimesh.exchange.ply.export_ply(tm, encoding="binary", vertex_normal=True))
        return self.mi.load_dict({"type": "ply", "filename": path, "bsdf": self._bsdf()})

    def _bsdf(self):
        s = self.scene
        rgb = {"type": "rgb", "value": s["base_color"].tolist()}
        if s["metalness"] >= 0.5:
            return {"type": "roughconductor", "distribution": "beckmann", "alpha": s["alpha"],
                    "material": "none", "specular_reflectance": rgb}
        return {"type": "roughplastic", "distribution": "beckmann", "alpha": s["alpha"], "diffuse_reflectance": rgb}

    def _sensor(self):
        s = self.scene
        w, h, k = s["width"], s["height"], s["K"]
        if abs(k[0, 0] - k[1, 1]) > 1e-6 * k[1, 1]:
            raise SceneError(f"K: Mitsuba's perspective sensor needs fx == fy, got {k[0, 0]} and {k[1, 1]}")
        return {
            "type": "perspective",
            "fov_axis": "y",
            "fov": 2 * math.degrees(math.atan(h / 2 / k[1, 1])),
            # Measured: with the x/y flip of CV_TO_MITSUBA, offset = (size/2 - c) / size.
            "principal_point_offset_x": (w / 2 - k[0, 2]) / w,
            "principal_point_offset_y": (h / 2 - k[1, 2]) / h,
            "near_clip": s["znear"],
            "far_clip": s["zfar"],
            "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"}, "pixel_format": "rgba"},
            "sampler": {"type": "independent", "sample_count": s["spp"]},
        }

    def _build(self, shape, n_lights):
        d = {
            "type": "scene",
            "integrator": {"type": "direct", "emitter_samples": n_lights, "bsdf_samples": 0},
            "sensor": self._sensor(),
            "object": shape,
        }
        for i in range(n_lights):
            d[f"light_{i}"] = {"type": "point", "position": [0.0, 0.0, 0.0], "intensity": {"type": "rgb", "value": 1.0}}
        return self.mi.load_dict(d)

    def _update(self, view):
        np, mi = self.np, self.mi
        inv = np.linalg.inv(pose_matrix(view))
        params = self.params[len(view["lights"])]
        params["sensor.to_world"] = mi.ScalarTransform4f((inv @ np.array(CV_TO_MITSUBA, dtype=np.float64)).tolist())
        for i, light in enumerate(view["lights"]):
            params[f"light_{i}.position"] = mi.ScalarPoint3f((inv[:3, :3] @ light["position"] + inv[:3, 3]).tolist())
            params[f"light_{i}.intensity.value"] = mi.Color3f((light["color"] * light["intensity"]).tolist())
        params.update()
        return self.scenes[len(view["lights"])]

    def render(self, view, index):
        """Returns (linear RGB float HxWx3, None, mask HxW bool); reading back forces evaluation."""
        img = self.np.array(self.mi.render(self._update(view), spp=self.scene["spp"], seed=index))
        return img[..., :3], None, img[..., 3] >= 0.5

    def depth(self, view, index, last):
        """Untimed depth-AOV pass, converted from near-clip ray distance t to z = t cos(theta) + near."""
        np, s = self.np, self.scene
        t = np.array(self.mi.render(self._update(view), integrator=self.aov, spp=1, seed=index))[..., 0]
        k_inv = np.linalg.inv(s["K"])
        u, v = np.meshgrid(np.arange(s["width"]) + 0.5, np.arange(s["height"]) + 0.5)
        rays = np.stack([u, v, np.ones_like(u)], -1) @ k_inv.T
        cos_theta = 1.0 / np.linalg.norm(rays, axis=-1)
        # The AOV pass jitters its own sub-pixel positions, so an edge pixel may hit in one pass only.
        return np.where(last[2] & (t > 0), t * cos_theta + s["znear"], 0.0)


# --------------------------------------------------------------------------- timing and output


def import_peer(name):
    """Imports the renderer's modules (timed apart from setup_s as import_s)."""
    import numpy  # noqa: F401
    import trimesh  # noqa: F401

    if name == "pyrender":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        import pyrender  # noqa: F401
    else:
        import drjit  # noqa: F401
        import mitsuba  # noqa: F401


def make_peer(name, scene, mesh, threads):
    if name == "pyrender":
        return PyrenderPeer(scene, mesh, threads)
    return MitsubaPeer(scene, mesh, threads, MITSUBA_VARIANTS[name])


def time_passes(peer, views, repeats):
    """An untimed warm-up pass over all views (JIT, shader and kernel caches), then `repeats` timed passes.

    Returns (first_frame_s, warmup_pass_s, times[repeat][view], outputs of the last pass, process CPU
    seconds per wall second over the timed passes: about `threads` when the renderer had the cores to
    itself, less when other processes competed for them).
    """
    warm = []
    for i, view in enumerate(views):
        t0 = time.perf_counter()
        peer.render(view, i)
        warm.append(time.perf_counter() - t0)
    times, last = [], [None] * len(views)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for r in range(repeats):
        times.append([])
        for i, view in enumerate(views):
            t0 = time.perf_counter()
            last[i] = peer.render(view, (1 + r) * len(views) + i)
            times[-1].append(time.perf_counter() - t0)
    cpu_per_wall = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    return warm[0], sum(warm), times, last, cpu_per_wall


def depth_at_centre(scene, view, depth):
    """Depth at the pixel where the object origin projects (0 when that pixel is background/outside)."""
    x, y, z = view["t"]
    k = scene["K"]
    u, v = int(math.floor(k[0, 0] * x / z + k[0, 2])), int(math.floor(k[1, 1] * y / z + k[1, 2]))
    if z <= 0 or not (0 <= u < scene["width"] and 0 <= v < scene["height"]):
        return 0.0
    return float(depth[v, u])


def save_images(out_dir, name, i, out, depth):
    import numpy as np
    from PIL import Image

    color, _, mask = out
    if color.dtype != np.uint8:  # linear radiance -> 8-bit sRGB
        c = np.clip(color, 0.0, 1.0)
        c = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
        color = np.round(c * 255).astype(np.uint8)
    base = Path(out_dir) / f"{name}_view{i:03d}"
    Image.fromarray(np.ascontiguousarray(color)).save(f"{base}_rgb.png")
    Image.fromarray((mask * 255).astype(np.uint8)).save(f"{base}_mask.png")
    d16 = np.clip(np.round(depth / DEPTH_SCALE), 0, 65535).astype(np.uint16)
    Image.fromarray(d16).save(f"{base}_depth.png")


def run_worker(name, scene_path, repeats, threads, save_dir):
    """Benchmarks one renderer in this process and returns its result dict."""
    t0 = time.perf_counter()
    import_peer(name)
    imported = time.perf_counter() - t0
    t0 = time.perf_counter()
    scene = load_scene(scene_path)
    mesh = load_mesh(scene)
    peer = make_peer(name, scene, mesh, threads)
    setup = time.perf_counter() - t0
    views = scene["views"]
    first, warmup, per_pass, last, cpu_per_wall = time_passes(peer, views, repeats)
    times = [t for p in per_pass for t in p]
    depths = [peer.depth(v, i, out) for i, (v, out) in enumerate(zip(views, last))]
    if save_dir:
        Path(save_dir).mkdir(parents=True, exist_ok=True)
        for i, (out, depth) in enumerate(zip(last, depths)):
            save_images(save_dir, name, i, out, depth)
    return {
        "ok": True,
        "s_per_view": statistics.median(times),
        "s_per_view_mean": statistics.fmean(times),
        "views_per_s": len(times) / sum(times),
        "first_frame_s": first,
        "warmup_pass_s": warmup,
        "view_median_s": [statistics.median(p[i] for p in per_pass) for i in range(len(views))],
        "setup_s": setup,
        "import_s": imported,
        "coverage": [float(out[2].mean()) for out in last],
        "depth_at_centre": [depth_at_centre(scene, v, d) for v, d in zip(views, depths)],
        "t_z": [float(v["t"][2]) for v in views],
        "lights": [len(v["lights"]) for v in views],
        "n_views": len(views),
        "repeats": repeats,
        "spp": scene["spp"],
        "threads": threads,
        "cpu_per_wall": cpu_per_wall,
        "triangles": int(len(mesh[1])),
        "update": peer.update,
        "version": peer.version,
    }


def spawn_worker(name, args):
    """Runs one renderer in a subprocess; any failure becomes {"ok": false, "error": ...}."""
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    with tempfile.TemporaryDirectory(prefix="bench_peers_") as tmp:
        result_path = os.path.join(tmp, "result.json")
        cmd = [sys.executable, os.path.abspath(__file__), "--worker", name, "--scene", args.scene,
               "--repeats", str(args.repeats), "--threads", str(args.threads), "--result-file", result_path]
        if args.save_images:
            cmd += ["--save-images", args.save_images]
        try:
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=args.timeout)
        except subprocess.TimeoutExpired:
            return {"ok": False, "error": f"timed out after {args.timeout} s"}
        if os.path.exists(result_path):
            return json.loads(Path(result_path).read_text())
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        errors = [line for line in lines if "error" in line.lower()][:1]
        tail = "\n".join(errors + lines[-4:])
        return {"ok": False, "error": f"worker exited with code {proc.returncode}: {tail}"}


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", required=True, help="scene JSON written by the Rust bench")
    p.add_argument("--repeats", type=int, default=3, help="timed passes over all views (default 3)")
    p.add_argument("--renderers", default=",".join(RENDERERS), help=f"comma list from {','.join(RENDERERS)}")
    p.add_argument("--out", help="write the results JSON here (always printed to stdout)")
    p.add_argument("--save-images", metavar="DIR", help="write {renderer}_viewNNN_{rgb,depth,mask}.png here")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="threads per renderer")
    p.add_argument("--timeout", type=float, default=1800, help="seconds allowed per renderer")
    p.add_argument("--worker", choices=RENDERERS, help=argparse.SUPPRESS)
    p.add_argument("--result-file", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.repeats < 1 or args.threads < 1:
        p.error("--repeats and --threads must be >= 1")
    return args


def worker_main(args):
    try:
        result = run_worker(args.worker, args.scene, args.repeats, args.threads, args.save_images)
    except Exception as e:  # noqa: BLE001 - reported as a failed renderer, not a crash
        traceback.print_exc()
        result = {"ok": False, "error": f"{type(e).__name__}: {e}"}
    Path(args.result_file).write_text(json.dumps(result))
    return 0


def main(argv=None):
    args = parse_args(argv)
    if args.worker:
        return worker_main(args)
    names = [n.strip() for n in args.renderers.split(",") if n.strip()]
    unknown = [n for n in names if n not in RENDERERS]
    if unknown:
        print(f"unknown renderer(s) {unknown}; choose from {RENDERERS}", file=sys.stderr)
        return 2
    try:
        load_scene(args.scene)  # fail fast on a bad scene instead of once per renderer
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    results = {}
    for name in names:
        print(f"[bench_peers] {name} ...", file=sys.stderr, flush=True)
        results[name] = spawn_worker(name, args)
        r = results[name]
        summary = f"{r['s_per_view'] * 1e3:.1f} ms/view" if r["ok"] else f"FAILED: {r['error']}"
        print(f"[bench_peers] {name}: {summary}", file=sys.stderr, flush=True)
    text = json.dumps(results, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
