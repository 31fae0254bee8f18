"""The per-point kernels against what this machine's cores can do: a small roofline.

Run with ``make bench`` (or ``python benchmarks/roofline.py``).  Prints, measured in this
run on this machine (CPU, cores and load first), all on one thread:

* the floating-point throughput a plain numba loop reaches here, in two builds of the same
  loop: with LLVM's vectoriser (packed SIMD instructions) and without it
  (``NUMBA_LOOP_VECTORIZE=0``, in a process of its own: scalar instructions), as
  Gflop/s, with the count of packed and scalar instructions in each build's assembly
  as the proof of which it is;
* the memory bandwidth of a large copy (numpy), GB/s;
* for each per-point kernel of a drawing (:func:`deltalib.kernels.point.stiffness_chunk`,
  kappa_s and eta_s; :func:`deltalib.kernels.point.errors_chunk`, Algorithm 1's errors
  at eps_d): its speed in points per second and ns per point on 256-point chunks of the
  case study's grid of W_P at G*, and that of the same kernel built without the
  vectoriser (its values the same to the bit); the floating-point operations of its compiled code
  (counted in numba's optimised LLVM IR of a build without the vectoriser, where one pass
  of the loop is one point; each operation once, so an upper estimate where a branch is
  not taken) and its calls into libm; the share of packed SIMD
  among its floating-point instructions; its Gflop/s and the share of each roof it
  reaches; the bytes it moves per point and so the bound memory puts on it.

The share of packed instructions says whether LLVM vectorised a kernel's loop over the
points (a vectorised loop keeps a scalar copy of its body for the last points, so about
half its instructions are packed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

from run import THESIS_EPS, THESIS_G, best_of, machine  # noqa: E402

#: Elements of the throughput loop's array: 4 KB, in the L1 cache of any x86 core.
LOOP_N = 512
#: Multiply-adds per element and pass of the throughput loop.
LOOP_DEPTH = 8

_CHAINS = 4
#: floating-point operations per element and pass: 3 adds to start the chains, LOOP_DEPTH
#: multiply-adds on each, 3 adds to join them and a multiply-add to scale the result
LOOP_FLOPS = 3 + 2 * _CHAINS * LOOP_DEPTH + 3 + 2

_LOOP = f"""
import numba, numpy as np, time, json, sys

@numba.njit(cache=False, nogil=True, error_model="numpy")
def loop(y, reps, a, c):
    n = y.shape[0]
    for _ in range(reps):
        for i in range(n):
            v0 = y[i]
            v1, v2, v3 = v0 + 1.0, v0 + 2.0, v0 + 3.0
{chr(10).join('            v0, v1, v2, v3 = v0 * a + c, v1 * a + c, v2 * a + c, v3 * a + c' for _ in range(LOOP_DEPTH))}
            y[i] = ((v0 + v1) + (v2 + v3)) * 0.25 - 1.5

y = np.ones({LOOP_N})
loop(y, 1, 0.999999, 1e-7)
reps = int(sys.argv[1])
best = float("inf")
for _ in range(int(sys.argv[2])):
    t = time.perf_counter()
    loop(y, reps, 0.999999, 1e-7)
    best = min(best, time.perf_counter() - t)
asm = loop.inspect_asm(loop.signatures[0])
print(json.dumps({{"seconds": best, "flops": {LOOP_FLOPS} * {LOOP_N} * reps, "asm": asm}}))
"""

#: x86 floating-point arithmetic on doubles: the mnemonic, then pd (packed) or sd (scalar).
_ARITH = r"^\s*v?(?:add|sub|mul|div|sqrt|min|max|fn?m(?:add|sub)\d*)"
_PACKED = re.compile(_ARITH + r"pd\b.*$", re.M)
_SCALAR = re.compile(_ARITH + r"sd\b", re.M)
#: LLVM IR floating-point operations on doubles, scalar or <N x double>.
_IR_OP = re.compile(r"= (fadd|fsub|fmul|fdiv)(?: \w+)* (<(\d+) x double>|double) ")
_IR_INTRINSIC = re.compile(r"call (?:\w+ )*(<(\d+) x double>|double) @(?:llvm\.)?(sqrt|fma|fmuladd)\b")
_IR_LIBM = re.compile(r"call (?:\w+ )*double @(acos|asin|atan2|atan|cos|sin|tan|exp|log|pow|cbrt|hypot)\b")


_WIDTH = {"xmm": 2, "ymm": 4, "zmm": 8}


def instructions(asm: str) -> tuple[int, int]:
    """(packed, scalar) double-precision arithmetic instructions in an assembly listing."""
    return len(_PACKED.findall(asm)), len(_SCALAR.findall(asm))


def lanes(asm: str) -> int:
    """Doubles per packed instruction: the widest register its packed arithmetic uses
    (xmm 2, ymm 4, zmm 8; 1 without packed arithmetic)."""
    found = [w for line in _PACKED.findall(asm) for reg, w in _WIDTH.items() if f"%{reg}" in line]
    return max(found, default=1)


def ir_flops(ir: str) -> tuple[int, dict]:
    """Floating-point operations in an LLVM IR listing (a <4 x double> operation counts 4;
    an FMA counts 2; a square root, LLVM's intrinsic or libm's, 1) and its other libm
    calls by name."""
    flops = 0
    for _op, vec, width in _IR_OP.findall(ir):
        flops += int(width) if width else 1
    for vec, width, name in _IR_INTRINSIC.findall(ir):
        flops += (int(width) if width else 1) * (2 if name != "sqrt" else 1)
    calls: dict = {}
    for name in _IR_LIBM.findall(ir):
        calls[name] = calls.get(name, 0) + 1
    return flops, calls


def _vectoriser(on: bool) -> dict:
    """This process's environment with numba's loop and SLP vectorisers on or off (numba
    reads them once, at import: a build without them needs a process of its own)."""
    flag = "1" if on else "0"
    return dict(os.environ, NUMBA_LOOP_VECTORIZE=flag, NUMBA_SLP_VECTORIZE=flag)


def loop_throughput(vectorise: bool, reps: int, repeat: int) -> dict:
    """The throughput loop in a process of its own (numba reads its vectoriser switches
    once, at import): Gflop/s and the (packed, scalar) instruction counts."""
    out = subprocess.run([sys.executable, "-c", _LOOP, str(reps), str(repeat)], env=_vectoriser(vectorise),
                         capture_output=True, text=True, check=True)
    data = json.loads(out.stdout)
    packed, scalar = instructions(data["asm"])
    return {"gflops": data["flops"] / data["seconds"] / 1e9, "packed": packed, "scalar": scalar,
            "lanes": lanes(data["asm"])}


def bandwidth(repeat: int) -> float:
    """GB/s of a 256 MB numpy copy (read and write counted)."""
    src = np.ones(32 * 1024 * 1024)
    dst = np.empty_like(src)
    t = best_of(lambda: np.copyto(dst, src), repeat)
    return 2 * src.nbytes / t / 1e9


def build_figures(name: str, repeat: int) -> dict:
    """One per-point kernel of deltalib.kernels.point, compiled in this process (not loaded
    from numba's cache, so that its IR and assembly can be read; the same source and flags
    as the cached one, under this process's vectoriser switches): its time on 16 chunks of
    the case study's grid, its floating-point operations and libm calls (IR) and its packed
    and scalar instructions (assembly), and a SHA-256 of its outputs' bytes."""
    import numba

    from deltalib import casestudy, workspace
    from deltalib.kernels import point
    from deltalib.kernels.status import CHUNK

    g = THESIS_G
    P = workspace.box_grid(casestudy.BOX, g.home, casestudy.GRID).reshape(-1, 3)
    P = P[np.random.default_rng(0).permutation(len(P))[:16 * CHUNK]]
    X, Y, Z = (np.ascontiguousarray(P[:, k]) for k in range(3))
    n = len(X)
    S, M = np.empty(n), np.empty(n)
    if name == "stiffness_chunk":
        outs = [np.empty(n), np.empty(n)]
        extra = (1.0,)
        moved = 8 * (3 + 4)  # x, y, z in; kappa, eta, status, measure out
    else:
        outs = [np.empty(n) for _ in range(4)]
        extra = (float(np.cos(THESIS_EPS)), float(np.sin(THESIS_EPS)))
        moved = 8 * (3 + 6)
    fresh = numba.njit(cache=False, nogil=True, error_model="numpy")(getattr(point, name).py_func)

    def run():
        for lo in range(0, n, CHUNK):
            sl = slice(lo, lo + CHUNK)
            fresh(X[sl], Y[sl], Z[sl], CHUNK, g.a, g.b, g.R, g.r, *extra, *(o[sl] for o in outs),
                  S[sl], M[sl])

    run()
    t = best_of(run, repeat)
    sig = fresh.signatures[0]
    asm = fresh.inspect_asm(sig)
    packed, scalar = instructions(asm)
    flops, calls = ir_flops(fresh.inspect_llvm(sig))
    return {"seconds": t, "points": n, "flops": flops, "libm_calls": calls, "packed": packed,
            "scalar": scalar, "lanes": lanes(asm), "bytes_per_point": moved,
            "values": hashlib.sha256(b"".join(o.tobytes() for o in (*outs, S, M))).hexdigest()}


def kernel_figures(name: str, repeat: int) -> dict:
    """:func:`build_figures` of the usual build (this process) and of a build without the
    vectoriser (a process of its own): its floating-point operations are those of one point,
    one pass of the loop, and its time says what the vectorisation gains."""
    vec = build_figures(name, repeat)
    out = subprocess.run([sys.executable, __file__, "--scalar-build", name, "--repeat", str(repeat)],
                         env=_vectoriser(False), capture_output=True, text=True, check=True)
    sca = json.loads(out.stdout)
    if sca["values"] != vec["values"]:
        raise SystemExit(f"{name}: the scalar build's values differ from the vectorised build's "
                         f"(SHA-256 of the outputs {sca['values'][:12]} and {vec['values'][:12]})")
    n = vec["points"]
    return {"points_per_s": n / vec["seconds"], "ns_per_point": vec["seconds"] / n * 1e9,
            "scalar_ns_per_point": sca["seconds"] / n * 1e9, "flops_per_point": sca["flops"],
            "libm_calls": sca["libm_calls"], "packed": vec["packed"], "scalar": vec["scalar"],
            "lanes": vec["lanes"], "bytes_per_point": vec["bytes_per_point"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=7, help="timings per figure, the fastest counts (default 7)")
    p.add_argument("--reps", type=int, default=200_000, help="passes of the throughput loop (default 200000)")
    p.add_argument("--scalar-build", metavar="KERNEL", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.scalar_build:  # the child of kernel_figures, under NUMBA_LOOP_VECTORIZE=0
        print(json.dumps(build_figures(args.scalar_build, args.repeat)))
        return 0
    if args.repeat < 1 or args.reps < 1:
        print(f"error: --repeat and --reps must be >= 1, got {args.repeat} and {args.reps}", file=sys.stderr)
        return 2

    for line in machine():
        print(line)
    t0 = time.perf_counter()
    simd = loop_throughput(True, args.reps, args.repeat)
    scalar = loop_throughput(False, args.reps, args.repeat)
    bw = bandwidth(args.repeat)
    print("\nthis machine, one thread (a plain numba loop of multiply-adds on an array in L1):")
    for label, d in (("with LLVM's vectoriser", simd), ("without it (scalar)", scalar)):
        wide = f" ({d['lanes']} doubles wide)" if d["packed"] else ""
        print(f"  {label:24s} {d['gflops']:7.2f} Gflop/s   assembly: {d['packed']:3d} packed{wide}, "
              f"{d['scalar']:3d} scalar double instructions")
    print(f"  SIMD / scalar            {simd['gflops'] / scalar['gflops']:7.2f}")
    print(f"  memory bandwidth (256 MB copy, numpy): {bw:.1f} GB/s")
    print("\nthe per-point kernels, one thread, 256-point chunks of the case study's grid at G*:")
    for name in ("stiffness_chunk", "errors_chunk"):
        k = kernel_figures(name, args.repeat)
        gflops = k["flops_per_point"] * k["points_per_s"] / 1e9
        share = k["packed"] / max(1, k["packed"] + k["scalar"])
        mem_bound = bw * 1e9 / k["bytes_per_point"]
        libm = ", ".join(f"{v} {n}" for n, v in sorted(k["libm_calls"].items())) or "none"
        print(f"  {name}:")
        print(f"    speed            {k['points_per_s'] / 1e6:7.2f} M points/s ({k['ns_per_point']:.1f} ns a point); "
              f"built without the vectoriser {k['scalar_ns_per_point']:.1f} ns a point "
              f"({k['scalar_ns_per_point'] / k['ns_per_point']:.2f} times the usual build's time), the same values")
        print(f"    compiled code    {k['flops_per_point']} flop per point (each operation once), libm calls: {libm}")
        print(f"    instructions     {k['packed']} packed ({k['lanes']} doubles wide), {k['scalar']} scalar "
              f"double ({100 * share:.0f}% packed)")
        print(f"    achieved         {gflops:7.2f} Gflop/s = {100 * gflops / scalar['gflops']:.0f}% of the scalar roof, "
              f"{100 * gflops / simd['gflops']:.0f}% of the SIMD roof")
        print(f"    memory roof      {k['bytes_per_point']} bytes a point: at most {mem_bound / 1e6:.0f} M points/s "
              f"({mem_bound / k['points_per_s']:.0f} times its speed: "
              + ("compute, not memory, bounds it)" if mem_bound > k["points_per_s"] else "memory bounds it)"))
    print(f"\nmeasured in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
