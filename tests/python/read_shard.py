#!/usr/bin/env python3
"""Independent checker of a latentfusion shard (docs/shards.md), using only tarfile, json and PIL.

Usage: python3 tests/python/read_shard.py SHARD_TAR

Groups the members by key as webdataset does (split at the first '.' of the basename), checks that each
object has its object.json and V complete views in the documented order, decodes every PNG (colour RGB
8-bit, depth 16-bit, mask 8-bit 0/255), reconstructs depth with depth_scale, and, when the index
shard-NNNNNN.json sits next to the tar, verifies tar_bytes and that every offset holds the member's
bytes. Prints a one-line summary; exits 1 on any problem.
"""

import io
import json
import os
import sys
import tarfile

from PIL import Image

PARTS = ("camera.json", "color.png", "depth.png", "mask.png")
CAMERA_FIELDS = {"width", "height", "K", "R", "t", "depth_scale"}
OPTIONAL_FIELDS = {"viewport", "full_frame"}


class ShardProblem(Exception):
    pass


def require(ok, message):
    if not ok:
        raise ShardProblem(message)


def read_members(path):
    """[(name, data offset, bytes)] in tar order, checking the reproducible-header rules."""
    members = []
    with tarfile.open(path, "r:") as tar:
        for info in tar:
            require(info.isreg(), f"{info.name}: not a regular file")
            require("/" not in info.name, f"{info.name}: member names have no '/'")
            require((info.mtime, info.uid, info.gid, info.mode) == (0, 0, 0, 0o644),
                    f"{info.name}: header not reproducible (mtime/uid/gid/mode)")
            require(info.uname == "" and info.gname == "", f"{info.name}: has owner names")
            members.append((info.name, info.offset_data, tar.extractfile(info).read()))
    return members


def group_by_key(members):
    """{key: {extension: bytes}} in tar order; a key's members must be contiguous, as webdataset needs."""
    samples, order = {}, []
    for name, _, data in members:
        key, _, ext = name.partition(".")
        require(ext, f"{name}: no '.' in the name")
        if not order or order[-1] != key:
            require(key not in samples, f"{name}: members of key {key!r} are not contiguous")
            samples[key] = {}
            order.append(key)
        require(ext not in samples[key], f"{name}: repeated member")
        samples[key][ext] = data
    return samples, order


def expected_order(key, views):
    return [f"{key}.object.json"] + [f"{key}.{v:03d}.{p}" for v in range(views) for p in PARTS]


def check_rotation(r, where):
    for i in range(3):
        for j in range(3):
            dot = sum(r[i][k] * r[j][k] for k in range(3))
            require(abs(dot - (1.0 if i == j else 0.0)) < 1e-3, f"{where}: R is not orthonormal")


def check_camera(camera, where):
    keys = set(camera)
    require(CAMERA_FIELDS <= keys <= CAMERA_FIELDS | OPTIONAL_FIELDS, f"{where}: fields {sorted(keys)}")
    k = camera["K"]
    require(k[0][0] > 0 and k[1][1] > 0 and k[0][1] == 0 and k[1][0] == 0 and k[2] == [0, 0, 1],
            f"{where}: K is not [[fx,0,cx],[0,fy,cy],[0,0,1]]")
    check_rotation(camera["R"], where)
    require(len(camera["t"]) == 3, f"{where}: t needs 3 values")
    require(camera["depth_scale"] > 0, f"{where}: depth_scale must be > 0")
    require("full_frame" not in camera or "viewport" in camera, f"{where}: full_frame without viewport")
    if "viewport" in camera:
        x0, y0, x1, y1 = camera["viewport"]
        require(x1 > x0 and y1 > y0, f"{where}: empty viewport")


def open_png(data, where, modes):
    image = Image.open(io.BytesIO(data))
    require(image.format == "PNG", f"{where}: not a PNG")
    require(image.mode in modes, f"{where}: mode {image.mode}, expected one of {modes}")
    image.load()
    return image


def check_view(key, v, sample):
    where = f"{key}.{v:03d}"
    camera = json.loads(sample[f"{v:03d}.camera.json"])
    check_camera(camera, f"{where}.camera.json")
    size = (camera["width"], camera["height"])
    color = open_png(sample[f"{v:03d}.color.png"], f"{where}.color.png", ("RGB",))
    depth = open_png(sample[f"{v:03d}.depth.png"], f"{where}.depth.png", ("I;16", "I;16B", "I"))
    mask = open_png(sample[f"{v:03d}.mask.png"], f"{where}.mask.png", ("L",))
    for name, image in (("color", color), ("depth", depth), ("mask", mask)):
        require(image.size == size, f"{where}.{name}.png: size {image.size}, camera says {size}")
    histogram = mask.histogram()
    require(sum(histogram) == histogram[0] + histogram[255], f"{where}.mask.png: values other than 0 and 255")
    low, high = depth.getextrema()
    require(0 <= low and high <= 65535, f"{where}.depth.png: counts outside 0..65535")
    return high * camera["depth_scale"]


def check_index(tar_path, members, samples, order):
    index_path = os.path.splitext(tar_path)[0] + ".json"
    if not os.path.exists(index_path):
        return False
    with open(index_path) as f:
        index = json.load(f)
    require(index["format"] == "latentfusion-shard" and index["version"] == 1, "index: format/version")
    require(index["tar"] == os.path.basename(tar_path), f"index: tar {index['tar']!r}")
    require(index["tar_bytes"] == os.path.getsize(tar_path), "index: tar_bytes differs from the file size")
    require([o["key"] for o in index["objects"]] == order, "index: keys differ from the tar's")
    offsets = {name: offset for name, offset, _ in members}
    data = {name: blob for name, _, blob in members}
    with open(tar_path, "rb") as raw:
        for entry in index["objects"]:
            require(entry["views"] == views_of(samples[entry["key"]]), f"index: {entry['key']}: views")
            require(sorted(entry["members"]) == sorted(expected_order(entry["key"], entry["views"])),
                    f"index: {entry['key']}: member list")
            for name, (offset, size) in entry["members"].items():
                require(offsets[name] == offset, f"index: {name}: offset {offset}, tar has {offsets[name]}")
                raw.seek(offset)
                require(raw.read(size) == data[name], f"index: {name}: bytes at the offset differ")
    return True


def views_of(sample):
    return sum(1 for ext in sample if ext.endswith(".camera.json"))


def check(tar_path):
    members = read_members(tar_path)
    samples, order = group_by_key(members)
    require(order, "no members")
    names = [name for name, _, _ in members]
    require(names == [n for key in order for n in expected_order(key, views_of(samples[key]))],
            "members are not in the documented order (object.json, then 000..V-1 x camera, color, depth, mask)")
    max_depth, views = 0.0, 0
    for key in order:
        json_object = json.loads(samples[key]["object.json"])
        require(isinstance(json_object, dict), f"{key}.object.json: not a JSON object")
        for v in range(views_of(samples[key])):
            max_depth = max(max_depth, check_view(key, v, samples[key]))
            views += 1
    indexed = check_index(tar_path, members, samples, order)
    index_note = "index offsets verified" if indexed else "no index"
    print(f"OK {os.path.basename(tar_path)}: {len(order)} objects, {views} views, "
          f"max depth {max_depth:.4f}, {index_note}")


def main(argv):
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    try:
        check(argv[1])
    except (ShardProblem, OSError, tarfile.TarError, json.JSONDecodeError, KeyError, ValueError, TypeError) as e:
        print(f"FAIL {argv[1]}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
