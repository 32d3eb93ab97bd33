#!/usr/bin/env python3
"""Time per op kind of the Burn training step, from `perf script` output of a `perf record -g` run
of the train-step bench's worker (docs/performance.md says how to record it).

Each sample's call stack (leaf first) is sorted into one kind: allocation (malloc/free and the
kernel's page faults), autodiff bookkeeping (time inside burn-autodiff itself), else the op whose
frame is nearest the leaf: convolution forward (2-D, 3-D), convolution backward (input, weight,
bias gradient), grid_sample_3d, 2x resampling (interpolate, pooling), Adam, the remaining
elementwise and reduction ops by name. Only samples under the trainer's step count
(`batch_gradients` or the optimizer). Prints the share and the milliseconds per step of each kind.

    perf script -i perf.data -F comm,tid,ip,sym --no-inline > perf.txt
    python3 scripts/perf_ops.py perf.txt --steps 20 --hz 997 [--threads 1]
"""

import argparse
import collections
import re
import sys

ALLOCATION = ("malloc", "free", "mi_", "_mid_memalign", "clear_page", "page_fault", "handle_mm", "do_anonymous",
              "folio", "munmap", "mmap")
BACKWARD_OP = re.compile(r"::(float_\w+|interpolate|avg_pool2d|log_sigmoid|\w+)::\w+ as burn_autodiff::ops::backward"
                         r"::Backward")
FORWARD_OP = re.compile(r"Autodiff<B,C>>::(\w+)")


def samples(path):
    """The call stacks (frame names, leaf first) of a `perf script` file."""
    stack = []
    with open(path, errors="replace") as f:
        for line in f:
            if not line.strip():
                if stack:
                    yield stack
                stack = []
            elif line[0] in " \t":
                parts = line.strip().split(" ", 1)
                stack.append(parts[1] if len(parts) > 1 else "?")
            else:
                stack = []
    if stack:
        yield stack


def kind(stack):
    """The op kind of one sample."""
    text = "\n".join(stack)
    leaf = stack[0]
    if any(k in leaf for k in ALLOCATION):
        return "allocation (malloc, free, page faults)"
    if leaf.startswith("burn_autodiff") or leaf.startswith("<burn_autodiff"):
        return "autodiff bookkeeping"
    rules = [
        # The trainer's kernels (trainer/src/ops).
        ("ConvBackward", lambda: "conv backward: " + ("input" if "input_grad" in text or "kernel::forward" in text
                                                      else "weight/bias")),
        ("conv::conv_autodiff", lambda: "conv forward " + ("2-D" if "EqualizedConv2d" in text else "3-D")),
        ("SampleBackward", lambda: "grid_sample_3d backward"),
        ("sample_autodiff", lambda: "grid_sample_3d forward"),
        ("LeakyReluBackward", lambda: "elementwise backward (LeakyReLU)"),
        ("leaky_relu_autodiff", lambda: "elementwise forward (LeakyReLU)"),
        ("FusedAdam", lambda: "Adam"),
        # Burn's own ops.
        ("conv2d::Conv2DWithBias", lambda: "conv backward: " + ("input" if "conv_transpose" in text else "weight/bias")),
        ("conv3d::Conv3DWithBias", lambda: "conv backward: " + ("input" if "conv_transpose" in text else "weight/bias")),
        ("Autodiff<B,C>>::conv2d", lambda: "conv forward 2-D"),
        ("Autodiff<B,C>>::conv3d", lambda: "conv forward 3-D"),
        ("float_select", lambda: "grid_sample_3d " + ("backward" if "execute_steps" in text else "forward")),
        ("ModuleOptimizer", lambda: "Adam"),
    ]
    for needle, name in rules:
        if needle in text:
            return name()
    if "AutodiffServer::execute_steps" in text:
        m = BACKWARD_OP.search(text)
        op = m.group(1) if m else None
    else:
        m = FORWARD_OP.search(text)
        op = m.group(1) if m else None
    direction = "backward" if "AutodiffServer::execute_steps" in text else "forward"
    if op in ("interpolate", "avg_pool2d"):
        return f"resampling {direction} ({op})"
    if op:
        return f"elementwise/reduce {direction} ({op.removeprefix('float_')})"
    return "other"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("perf_script", help="output of `perf script -F comm,tid,ip,sym --no-inline`")
    parser.add_argument("--steps", type=int, required=True, help="steps recorded (warm-up included if recorded)")
    parser.add_argument("--hz", type=float, required=True, help="perf record -F")
    parser.add_argument("--threads", type=int, default=1, help="threads sampled in parallel")
    args = parser.parse_args()
    counts = collections.Counter()
    for stack in samples(args.perf_script):
        if any("batch_gradients" in f or "ModuleOptimizer" in f for f in stack):
            counts[kind(stack)] += 1
    total = sum(counts.values())
    if not total:
        sys.exit("perf_ops.py: no sample under batch_gradients or the optimizer (record with --call-graph dwarf)")
    ms = lambda n: 1e3 * n / args.hz / args.steps / args.threads  # noqa: E731
    print(f"{'kind':<48} {'share':>7} {'ms/step':>9}")
    for name, n in counts.most_common():
        print(f"{name:<48} {100 * n / total:6.1f}% {ms(n):9.1f}")
    print(f"{'total':<48} {100.0:6.1f}% {ms(total):9.1f}  ({total} samples)")


if __name__ == "__main__":
    main()
