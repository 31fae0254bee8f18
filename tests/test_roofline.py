"""The roofline benchmark's counts (benchmarks/roofline.py): floating-point operations read
from numba's LLVM IR and packed / scalar instructions read from its assembly, checked on
functions whose operations are known."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numba
import numpy as np

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "roofline.py"
_spec = importlib.util.spec_from_file_location("roofline", _PATH)
roofline = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(roofline)


def test_ir_flops_counts_the_operations_of_a_known_function():
    @numba.njit(cache=False)
    def five(x, y):  # a multiply, a division, an addition, a square root, a subtraction
        return x * y + x / y - math.sqrt(x)

    assert five(4.0, 2.0) == 8.0 + 2.0 - 2.0
    flops, calls = roofline.ir_flops(five.inspect_llvm(five.signatures[0]))
    assert flops == 5
    assert calls == {}


def test_ir_flops_counts_libm_calls_and_vector_widths():
    ir = """
  %1 = fmul <4 x double> %a, %b
  %2 = fadd fast double %1, %c
  %3 = call double @llvm.fma.f64(double %x, double %y, double %z)
  %4 = call double @atan2(double %p, double %q)
  %5 = call contract <2 x double> @llvm.sqrt.v2f64(<2 x double> %v)
"""
    flops, calls = roofline.ir_flops(ir)
    assert flops == 4 + 1 + 2 + 2
    assert calls == {"atan2": 1}


def test_packed_and_scalar_instructions_of_a_vectorised_loop():
    @numba.njit(cache=False)
    def axpy(y, x, a):
        for i in range(y.shape[0]):
            y[i] = a * x[i] + y[i]

    y, x = np.ones(64), np.arange(64.0)
    axpy(y, x, 2.0)
    assert np.array_equal(y, 1.0 + 2.0 * np.arange(64.0))
    asm = axpy.inspect_asm(axpy.signatures[0])
    packed, scalar = roofline.instructions(asm)
    # x86-64 always has SSE2: LLVM vectorises this loop (packed) and keeps a scalar
    # copy of its body for the last elements
    assert packed > 0 and scalar > 0
    assert roofline.lanes(asm) >= 2
    assert roofline.instructions("  vmulsd %xmm1, %xmm0, %xmm0\n  vaddpd %ymm2, %ymm1, %ymm0\n") == (1, 1)
    assert roofline.lanes("  vaddpd %ymm2, %ymm1, %ymm0\n  addpd %xmm1, %xmm0\n") == 4
    assert roofline.lanes("  vmulsd %xmm1, %xmm0, %xmm0\n") == 1
