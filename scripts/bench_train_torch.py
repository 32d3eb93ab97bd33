#!/usr/bin/env python3
"""PyTorch side of the trainer's train_step bench: the LatentFusion network of a LatentFusionConfig,
written in PyTorch, trained for a few steps on the batch the Rust bench wrote, and timed.

The Rust bench (trainer/benches/train_step.rs) writes SPEC.json (the model config as the trainer's
serde JSON, the batch shape, the cameras, the optimizer and step counts) and a raw little-endian f32
file with the images, runs this script (set up by scripts/setup_torch.sh) and compares its result with
its own Burn run. Every layer mirrors a file of trainer/src (named in each docstring); the state-dict
keys equal the Burn module paths, so `"weights"` (a safetensors export of the Burn model) loads with
every key and shape matching, and the two sides then train the same network from the same weights
on the same data.

One step: encode the input views, render the target views, L1 depth + BCE mask loss on the target
views (paper §3.4, weights from the spec), backward, Adam. Prints progress to stderr and one JSON line
to stdout: parameter count, per-step seconds and losses, median step time, peak RSS (ru_maxrss) and
the RSS before the model was built, and with "profile" the per-stage seconds of extra steps.
"""

import argparse
import json
import math
import resource
import statistics
import struct
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

LRELU_SLOPE = 0.2  # blocks/block.rs
PIXEL_NORM_EPS = 1e-8  # blocks/pixel_norm.rs
OBJECT_RADIUS = 0.5  # config.rs: the object cube is [-0.5, 0.5]^3
COORD_CHANNELS = 3  # fusion.rs
STAGES = ("g_pix", "p_up+g_cam", "T_c->o", "g_obj+fusion", "h_obj", "T_o->c", "h_cam",
          "p_down+h_pix+heads", "loss", "backward", "optimizer")


class SpecError(ValueError):
    """Malformed spec or data file; the message names the file and the field."""


# --------------------------------------------------------------------------- block strings


def parse_stack(text, field):
    """`"64,D,128,U,256"` -> (input width, [(c_in, c_out, resample)]) as blocks/spec.rs: StackSpec.

    A D or U makes the next block down- or upsample after its convolutions ("K": keep)."""
    tokens = [t.strip() for t in text.split(",")]

    def width(token):
        if not token.isdigit() or int(token) == 0:
            raise SpecError(f"{field}: expected a positive channel count, got {token!r} in {text!r}")
        return int(token)

    channels = width(tokens[0])
    blocks, resample, last = [], None, channels
    for token in tokens[1:]:
        if token in ("D", "U"):
            if resample is not None:
                raise SpecError(f"{field}: {token!r} follows another D/U in {text!r}")
            resample = token
        else:
            blocks.append((last, width(token), resample or "K"))
            last, resample = blocks[-1][1], None
    if resample is not None:
        raise SpecError(f"{field}: a trailing D/U in {text!r}")
    return channels, blocks


def parse_unet(text, field):
    """`"down:up"` -> (down stack, up stack) as blocks/spec.rs: UNetSpec."""
    parts = text.split(":")
    if len(parts) != 2:
        raise SpecError(f"{field}: a U-Net needs exactly one ':' in {text!r}")
    return parse_stack(parts[0], field), parse_stack(parts[1], field)


def stack_out(stack):
    channels, blocks = stack
    return blocks[-1][1] if blocks else channels


def side_after(stack, side):
    for _, _, resample in stack[1]:
        side = side // 2 if resample == "D" else side * 2 if resample == "U" else side
    return side


# --------------------------------------------------------------------------- layers (trainer/src/blocks)


class EqualizedConv(nn.Module):
    """blocks/equalized.rs: weight N(0, 1) (zeros for the depth head), zero bias, He scale at run time."""

    def __init__(self, rank, c_in, c_out, kernel, zero=False):
        super().__init__()
        shape = (c_out, c_in) + (kernel,) * rank
        self.weight = nn.Parameter(torch.zeros(shape) if zero else torch.randn(shape))
        self.bias = nn.Parameter(torch.zeros(c_out))
        self.scale = math.sqrt(2.0 / (c_in * kernel**rank))
        self.padding = kernel // 2
        self.conv = F.conv2d if rank == 2 else F.conv3d

    def forward(self, x):
        return self.conv(x, self.weight * self.scale, self.bias, padding=self.padding)


def pixel_norm(x):
    """blocks/pixel_norm.rs."""
    return x / (x.pow(2).mean(dim=1, keepdim=True) + PIXEL_NORM_EPS).sqrt()


class Block(nn.Module):
    """blocks/block.rs: (conv3 -> LReLU -> PixelNorm) x 2, then the resampling (ops/resample.rs: a 0.5x
    bilinear/trilinear resize with align_corners=False is a 2^rank average pool). `style` is
    (block_convs, pixel_norm) of the model config: one stage and/or no PixelNorm."""

    def __init__(self, rank, c_in, c_out, resample, style):
        super().__init__()
        convs, self.norm = style
        self.conv1 = EqualizedConv(rank, c_in, c_out, 3)
        self.conv2 = EqualizedConv(rank, c_out, c_out, 3) if convs > 1 else None
        self.rank, self.resample = rank, resample

    def stage(self, conv, x):
        x = F.leaky_relu(conv(x), LRELU_SLOPE)
        return pixel_norm(x) if self.norm else x

    def forward(self, x):
        x = self.stage(self.conv1, x)
        if self.conv2 is not None:
            x = self.stage(self.conv2, x)
        if self.resample == "D":
            return (F.avg_pool2d if self.rank == 2 else F.avg_pool3d)(x, 2)
        if self.resample == "U":
            mode = "bilinear" if self.rank == 2 else "trilinear"
            return F.interpolate(x, scale_factor=2, mode=mode, align_corners=False)
        return x


class BlockStack3d(nn.Module):
    """blocks/block.rs: BlockStack3d (g_cam, h_obj, h_cam and g_obj's blocks)."""

    def __init__(self, stack, style):
        super().__init__()
        self.blocks = nn.ModuleList(Block(3, i, o, r, style) for i, o, r in stack[1])

    def forward(self, x):
        for block in self.blocks:
            x = block(x)
        return x


class UNet2d(nn.Module):
    """blocks/unet.rs: optional 1x1 input conv + LReLU, down blocks, up blocks (up block i in
    1..max(min(#down, #up), 1) concatenates the i-th newest down output), optional 1x1 output conv."""

    def __init__(self, spec, style, channels_in=None, channels_out=None):
        super().__init__()
        down, up = spec
        self.skip_end = max(min(len(down[1]), len(up[1])), 1)
        self.input_block = EqualizedConv(2, channels_in, down[0], 1) if channels_in else None
        self.down_blocks = nn.ModuleList(Block(2, i, o, r, style) for i, o, r in down[1])
        self.up_blocks = nn.ModuleList(
            Block(2, i + (i if 1 <= k < self.skip_end else 0), o, r, style) for k, (i, o, r) in enumerate(up[1]))
        self.output_block = EqualizedConv(2, stack_out(up), channels_out, 1) if channels_out else None

    def forward(self, x):
        if self.input_block is not None:
            x = F.leaky_relu(self.input_block(x), LRELU_SLOPE)
        skips = []
        for block in self.down_blocks:
            x = block(x)
            skips.append(x)
        for k, block in enumerate(self.up_blocks):
            if 1 <= k < self.skip_end:
                x = torch.cat([x, skips[len(skips) - 1 - k]], 1)
            x = block(x)
        return self.output_block(x) if self.output_block is not None else x


# --------------------------------------------------------------------------- the network


class PixelEncoder(nn.Module):
    """modeling/pixel_encoder.rs: g_pix on [RGB, (depth), mask]."""

    def __init__(self, spec, input_depth, style):
        super().__init__()
        self.unet = UNet2d(spec, style, channels_in=4 + int(input_depth))

    def forward(self, color, mask, depth):
        return self.unet(torch.cat([color, mask] if depth is None else [color, depth, mask], 1))


class Unproject(nn.Module):
    """modeling/unproject.rs: p_up, 1x1 conv to C'·D, LReLU, PixelNorm, factored into [C', D]."""

    def __init__(self, c_in, c_out, depth):
        super().__init__()
        self.conv = EqualizedConv(2, c_in, c_out * depth, 1)
        self.channels, self.depth = c_out, depth

    def forward(self, x):
        n, _, h, w = x.shape
        return pixel_norm(F.leaky_relu(self.conv(x), LRELU_SLOPE)).reshape(n, self.channels, self.depth, h, w)


class ObjectEncoder(nn.Module):
    """modeling/object_encoder.rs: g_obj blocks + 1x1x1 conv."""

    def __init__(self, stack, style):
        super().__init__()
        self.blocks = BlockStack3d(stack, style)
        self.output_block = EqualizedConv(3, stack_out(stack), stack_out(stack), 1)

    def forward(self, x):
        return self.output_block(self.blocks(x))


class ConvGru(nn.Module):
    """fusion.rs: ConvGru (no tanh on the candidate, as the original)."""

    def __init__(self, channels):
        super().__init__()
        c_in = 2 * channels + COORD_CHANNELS
        self.update_gate = EqualizedConv(3, c_in, channels, 3)
        self.reset_gate = EqualizedConv(3, c_in, channels, 3)
        self.out_gate = EqualizedConv(3, c_in, channels, 3)

    def forward(self, x, state):
        both = torch.cat([x, state], 1)
        update = torch.sigmoid(self.update_gate(both))
        reset = torch.sigmoid(self.reset_gate(both))
        candidate = self.out_gate(torch.cat([x, state * reset], 1))
        return state * (1 - update) + candidate * update


class Fusion(nn.Module):
    """fusion.rs: the mean over views, or the GRU from view 0 over views 1..V-1 with (z, y, x) coords."""

    def __init__(self, channels, kind):
        super().__init__()
        self.gru = ConvGru(channels) if kind == "gru" else None

    def forward(self, views):
        if self.gru is None:
            return views.mean(dim=1)
        b, v, _, d, h, w = views.shape
        axes = [torch.linspace(-1.0, 1.0, n) for n in (d, h, w)]
        coords = torch.stack(torch.meshgrid(*axes, indexing="ij")).expand(b, COORD_CHANNELS, d, h, w)
        state = views[:, 0]
        for i in range(1, v):
            state = self.gru(torch.cat([views[:, i], coords], 1), state)
        return state


class Project(nn.Module):
    """rendering/project.rs: p_down, [C, D] flattened to C·D channels, 1x1 conv, LReLU, PixelNorm."""

    def __init__(self, c_in, depth, c_out):
        super().__init__()
        self.conv = EqualizedConv(2, c_in * depth, c_out, 1)

    def forward(self, x):
        n, c, d, h, w = x.shape
        return pixel_norm(F.leaky_relu(self.conv(x.reshape(n, c * d, h, w)), LRELU_SLOPE))


class Heads(nn.Module):
    """rendering/heads.rs: tanh depth (zero-initialised weight) and mask logits."""

    def __init__(self, c_in):
        super().__init__()
        self.depth = EqualizedConv(2, c_in, 1, 1, zero=True)
        self.mask = EqualizedConv(2, c_in, 1, 1)

    def forward(self, x):
        return torch.tanh(self.depth(x)), self.mask(x)


def _lattice(dims, coord):
    """transform.rs: voxel_lattice, [1, D·H·W, 3] points (x, y, z), rows ordered (k, j, i)."""
    z, y, x = torch.meshgrid(*[coord(n) for n in dims], indexing="ij")
    return torch.stack([x, y, z], -1).reshape(1, -1, 3)


def camera_to_object(volume, cams, size):
    """transform.rs: camera_to_object (T_c->o): object voxel centres projected into the frustum."""
    b = volume.shape[0]
    r = OBJECT_RADIUS
    points = _lattice((size,) * 3, lambda n: torch.linspace(-r, r, n))
    x_c = points.expand(b, -1, 3) @ cams["rotation"].transpose(1, 2) + cams["translation"][:, None, :]
    image = x_c @ cams["intrinsics"].transpose(1, 2)
    depth = image[..., 2:3]
    vp = cams["viewport"]

    def normalise(axis):
        lo = vp[:, axis, None, None]
        extent = vp[:, axis + 2, None, None] - lo
        return (image[..., axis:axis + 1] / depth - lo) / extent * 2.0 - 1.0

    gz = (x_c[..., 2:3] - cams["translation"][:, 2, None, None]) / r
    grid = torch.cat([normalise(0), normalise(1), gz], 2).reshape(b, size, size, size, 3)
    return F.grid_sample(volume, grid, mode="bilinear", padding_mode="border", align_corners=False)


def object_to_camera(volume, cams, size):
    """transform.rs: object_to_camera (T_o->c): frustum cell centres back-projected into the cube."""
    b, _, nz, ny, nx = volume.shape
    d, h, w = size
    r = OBJECT_RADIUS
    a = _lattice(size, lambda n: (torch.arange(n, dtype=torch.float32) + 0.5) / n)
    vp, k, t = cams["viewport"], cams["intrinsics"], cams["translation"]
    col = lambda m, i: m[:, i, None, None]  # noqa: E731 - [B, 1, 1]
    u = col(vp, 0) + a[..., 0:1] * (col(vp, 2) - col(vp, 0))
    v = col(vp, 1) + a[..., 1:2] * (col(vp, 3) - col(vp, 1))
    z = (col(t, 2) - r) + a[..., 2:3] * (2.0 * r)
    y_n = (v - k[:, 1, 2, None, None]) / k[:, 1, 1, None, None]
    x_n = (u - k[:, 0, 2, None, None] - k[:, 0, 1, None, None] * y_n) / k[:, 0, 0, None, None]
    x_c = torch.cat([x_n * z, y_n * z, z], 2)
    x_o = (x_c - t[:, None, :]) @ cams["rotation"]
    scale = torch.tensor([(n - 1.0) / n / r for n in (nx, ny, nz)]).reshape(1, 1, 3)
    grid = (x_o * scale).reshape(b, d, h, w, 3)
    return F.grid_sample(volume, grid, mode="bilinear", padding_mode="border", align_corners=False)


class LatentFusion(nn.Module):
    """latentfusion.rs: the whole network, with the Burn module's field names."""

    def __init__(self, config):
        super().__init__()
        pix = parse_unet(config["pixel_encoder"], "pixel_encoder")
        cam = parse_stack(config["camera_encoder"], "camera_encoder")
        obj = parse_stack(config["object_encoder"], "object_encoder")
        latent = stack_out(obj)
        hobj = (latent, []) if config["object_decoder"].strip() == "none" else parse_stack(
            config["object_decoder"], "object_decoder")
        hcam = parse_stack(config["camera_decoder"], "camera_decoder")
        hpix = parse_unet(config["pixel_decoder"], "pixel_decoder")
        feature_side = side_after(pix[1], side_after(pix[0], config["image_size"]))
        projected_side = side_after(hcam, side_after(hobj, side_after(obj, config["voxels"])))
        style = (config.get("block_convs", 2), config.get("pixel_norm", True))
        self.pixel_encoder = PixelEncoder(pix, config["input_depth"], style)
        self.unproject = Unproject(stack_out(pix[1]), cam[0], feature_side)
        self.camera_encoder = BlockStack3d(cam, style)
        self.object_encoder = ObjectEncoder(obj, style)
        self.fusion = Fusion(latent, config["fusion"])
        self.object_decoder = BlockStack3d(hobj, style)
        self.camera_decoder = BlockStack3d(hcam, style)
        self.project = Project(stack_out(hcam), projected_side, hpix[0][0])
        self.pixel_decoder = UNet2d(hpix, style)
        self.heads = Heads(stack_out(hpix[1]))
        self.voxels = config["voxels"]

    def encode(self, color, mask, depth, cams, mark):
        b, v = color.shape[:2]
        views = lambda x: x.reshape(b * v, *x.shape[2:])  # noqa: E731
        z = self.pixel_encoder(views(color), views(mask), None if depth is None else views(depth))
        mark("g_pix")
        z = self.camera_encoder(self.unproject(z))
        mark("p_up+g_cam")
        z = camera_to_object(z, cams, self.voxels)
        mark("T_c->o")
        z = self.object_encoder(z)
        latent = self.fusion(z.reshape(b, v, *z.shape[1:]))
        mark("g_obj+fusion")
        return latent

    def render(self, latent, cams, views, mark):
        z = self.object_decoder(latent)
        mark("h_obj")
        b, c, d, h, w = z.shape
        z = z.unsqueeze(1).expand(b, views, c, d, h, w).reshape(b * views, c, d, h, w)
        z = object_to_camera(z, cams, (d, h, w))
        mark("T_o->c")
        z = self.camera_decoder(z)
        mark("h_cam")
        depth, mask_logits = self.heads(self.pixel_decoder(self.project(z)))
        mark("p_down+h_pix+heads")
        return depth, mask_logits


# --------------------------------------------------------------------------- spec, data and weights


def _field(src, obj, name, kind):
    if not isinstance(obj, dict) or name not in obj:
        raise SpecError(f"{src}: missing field {name!r}")
    value = obj[name]
    if kind is int and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        raise SpecError(f"{src}: {name}: expected a non-negative integer, got {value!r}")
    if kind is float and (isinstance(value, bool) or not isinstance(value, (int, float))):
        raise SpecError(f"{src}: {name}: expected a number, got {value!r}")
    if kind not in (int, float) and not isinstance(value, kind):
        raise SpecError(f"{src}: {name}: expected {kind.__name__}, got {value!r}")
    return value


def load_spec(path):
    try:
        spec = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise SpecError(f"{path}: {e}") from None
    for name in ("objects", "views_in", "views_out", "warmup", "steps", "threads", "seed"):
        _field(path, spec, name, int)
    config = _field(path, spec, "config", dict)
    for name in ("image_size", "voxels"):
        _field(f"{path}: config", config, name, int)
    _field(f"{path}: config", config, "input_depth", bool)
    for name in ("pixel_encoder", "camera_encoder", "object_encoder", "object_decoder", "camera_decoder",
                 "pixel_decoder", "fusion"):
        _field(f"{path}: config", config, name, str)
    opt = _field(path, spec, "optimizer", dict)
    for name in ("lr", "epsilon"):
        _field(f"{path}: optimizer", opt, name, float)
    betas = _field(f"{path}: optimizer", opt, "betas", list)
    if len(betas) != 2:
        raise SpecError(f"{path}: optimizer.betas: expected 2 numbers, got {betas!r}")
    for name in ("depth_weight", "mask_weight"):
        _field(f"{path}: loss", _field(path, spec, "loss", dict), name, float)
    return spec


def load_arrays(spec_path, spec):
    """The data file's arrays, in the order and shapes the spec lists, as tensors."""
    data = _field(spec_path, spec, "data", dict)
    file = Path(spec_path).parent / _field(f"{spec_path}: data", data, "file", str)
    try:
        flat = np.fromfile(file, dtype="<f4")
    except OSError as e:
        raise SpecError(f"{file}: {e}") from None
    arrays, offset = {}, 0
    for entry in _field(f"{spec_path}: data", data, "arrays", list):
        name = _field(f"{spec_path}: data.arrays", entry, "name", str)
        shape = _field(f"{spec_path}: data.arrays.{name}", entry, "shape", list)
        count = math.prod(shape)
        if offset + count > flat.size:
            raise SpecError(f"{file}: holds {flat.size} floats, but array {name!r} needs {offset + count}")
        arrays[name] = torch.from_numpy(flat[offset:offset + count].copy()).reshape(shape)
        offset += count
    if offset != flat.size:
        raise SpecError(f"{file}: holds {flat.size} floats, the spec's arrays {offset}")
    return arrays


def load_cameras(spec_path, spec, role, count):
    cams = _field(f"{spec_path}: cameras", _field(spec_path, spec, "cameras", dict), role, dict)
    shapes = {"intrinsics": (count, 3, 3), "rotation": (count, 3, 3), "translation": (count, 3), "viewport": (count, 4)}
    out = {}
    for name, shape in shapes.items():
        value = np.asarray(_field(f"{spec_path}: cameras.{role}", cams, name, list), dtype=np.float32)
        if value.shape != shape:
            raise SpecError(f"{spec_path}: cameras.{role}.{name}: expected shape {shape}, got {value.shape}")
        out[name] = torch.from_numpy(value)
    return out


def load_safetensors(path):
    """A safetensors file of f32 tensors (the Burn export) as a state dict."""
    raw = Path(path).read_bytes()
    (size,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + size])
    body = memoryview(raw)[8 + size:]
    state = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        if info["dtype"] != "F32":
            raise SpecError(f"{path}: {name}: dtype {info['dtype']}, expected F32")
        start, end = info["data_offsets"]
        state[name] = torch.from_numpy(np.frombuffer(body[start:end], dtype="<f4").copy()).reshape(info["shape"])
    return state


# --------------------------------------------------------------------------- the benchmark


def rss_mb(field):
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    return float("nan")


def train_step(model, optim, batch, weights, mark):
    """One step; returns the loss (before the update)."""
    optim.zero_grad(set_to_none=True)
    latent = model.encode(batch["input_color"], batch["input_mask"], batch.get("input_depth"), batch["cams_in"], mark)
    depth, logits = model.render(latent, batch["cams_out"], batch["views_out"], mark)
    b, v = batch["target_depth"].shape[:2]
    target_depth = batch["target_depth"].reshape(b * v, *batch["target_depth"].shape[2:])
    target = (batch["target_mask"].reshape(b * v, *batch["target_mask"].shape[2:]) + 1.0) * 0.5
    depth_loss = (depth - target_depth).abs().mean()
    mask_loss = ((1.0 - target) * logits - F.logsigmoid(logits)).mean()  # losses.rs: mask_bce
    loss = depth_loss * weights[0] + mask_loss * weights[1]
    value = loss.item()
    mark("loss")
    loss.backward()
    mark("backward")
    optim.step()
    mark("optimizer")
    return value


class StageTimer:
    def __init__(self):
        self.seconds = {}
        self.last = time.perf_counter()

    def __call__(self, stage):
        now = time.perf_counter()
        self.seconds[stage] = self.seconds.get(stage, 0.0) + now - self.last
        self.last = now


def run(spec_path, spec):
    threads = spec["threads"]
    torch.set_num_threads(max(threads, 1))
    torch.manual_seed(spec["seed"])
    base_mb = rss_mb("VmRSS")
    config = spec["config"]
    try:
        model = LatentFusion(config)
    except SpecError as e:
        raise SpecError(f"{spec_path}: config.{e}") from None
    params = sum(p.numel() for p in model.parameters())
    if spec.get("weights"):
        try:
            missing, unexpected = model.load_state_dict(load_safetensors(spec["weights"]), strict=False)
        except RuntimeError as e:  # a shape mismatch
            raise SpecError(f"{spec['weights']}: {e}") from None
        if missing or unexpected:
            raise SpecError(f"{spec['weights']}: keys differ from the PyTorch model: missing {missing}, "
                            f"unexpected {unexpected}")
    arrays = load_arrays(spec_path, spec)
    b, v_in, v_out = spec["objects"], spec["views_in"], spec["views_out"]
    batch = dict(arrays, cams_in=load_cameras(spec_path, spec, "input", b * v_in),
                 cams_out=load_cameras(spec_path, spec, "target", b * v_out), views_out=v_out)
    if not config["input_depth"]:
        batch.pop("input_depth", None)
    opt = spec["optimizer"]
    optim = torch.optim.Adam(model.parameters(), lr=opt["lr"], betas=tuple(opt["betas"]), eps=opt["epsilon"])
    weights = (spec["loss"]["depth_weight"], spec["loss"]["mask_weight"])
    no_mark = lambda _stage: None  # noqa: E731
    seconds, losses, cpu = [], [], 0.0
    for step in range(spec["warmup"] + spec["steps"]):
        start, start_cpu = time.perf_counter(), time.process_time()
        losses.append(train_step(model, optim, batch, weights, no_mark))
        seconds.append(time.perf_counter() - start)
        if step >= spec["warmup"]:
            cpu += time.process_time() - start_cpu
        print(f"[torch] step {step + 1}: {seconds[-1]:.3f} s, loss {losses[-1]:.6f}", file=sys.stderr)
    timed = seconds[spec["warmup"]:]
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    profile = None
    if spec.get("profile"):
        timer_runs = []
        for _ in range(spec["steps"]):
            timer = StageTimer()
            train_step(model, optim, batch, weights, timer)
            timer_runs.append(timer.seconds)
        profile = {s: statistics.median(r[s] for r in timer_runs) for s in STAGES}
    return {
        "ok": True, "params": params, "step_s": seconds, "timed_s": timed,
        "median_s": statistics.median(timed) if timed else None, "min_s": min(timed) if timed else None,
        "losses": losses, "peak_mb": peak_mb, "base_mb": base_mb,
        "cpu_per_wall": cpu / sum(timed) if timed else None, "threads": torch.get_num_threads(),
        "version": f"torch {torch.__version__}, mkldnn {torch.backends.mkldnn.is_available()}",
        "profile": profile,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--spec", required=True, help="SPEC.json written by trainer/benches/train_step.rs")
    args = parser.parse_args()
    try:
        spec = load_spec(args.spec)
        result = run(args.spec, spec)
    except SpecError as e:
        print(f"bench_train_torch.py: {e}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
