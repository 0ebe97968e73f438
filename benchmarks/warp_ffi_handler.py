"""The host-side Python work of one MJX-Warp step call, measured without a GPU.

    python benchmarks/warp_ffi_handler.py

Every `mjx.step` on MJX-Warp is an XLA FFI call into `warp.jax_callable`, whose handler is
Python. In its default graph mode (GraphMode.WARP), before it replays the CUDA graph captured for
a call, it reads the address of every array buffer of the call frame and hashes them to find that
graph (warp/_src/jax/ffi.py, `ffi_callback`). This script traces MJX's step for two robots on
Warp's CPU device, takes the array counts of the FFI callable MJX registered, and times that
reading and hashing, exactly as the handler writes it, over a call frame of as many buffers laid
out as XLA's (ctypes structs of warp's own `XLA_FFI_Buffer`). It is a floor of the handler's
cost per call on this host's CPU, not a GPU timing: the GPU's step adds its graph launch. With
`physics_steps` fused steps a control tick pays it once instead of once per physics step; with
its packed model (the `_packed` shims) the model's fields are one buffer, not ~435.

Writes benchmarks/results/warp-ffi-handler-<host>-<date>.json.
"""

from __future__ import annotations

import argparse
import ctypes
import pathlib
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import records  # benchmarks/ is the script's folder
from mjx_cpg import cli, physics_steps, population, rollout

RESULTS = pathlib.Path(__file__).resolve().parent / "results"


def step_callables(n_substeps: int = 2):
    """The FFI callables MJX-Warp registered for one step and for a fused tick, each with the
    model's fields in their own buffers (MJX's way) and packed in one, by shim name."""
    ev = population.PopulationEvaluator(rollout.Scenario(duration=0.1), impl="warp")
    d0 = ev.initial_data(2)
    ds = jax.vmap(lambda u: d0.replace(ctrl=d0.ctrl + u))(jnp.array([0.0, 0.1]))
    for fused in (False, True):
        for packed in (False, True):
            def walk(ds, fused=fused, packed=packed):
                pm = (physics_steps.packed_model(ev._mx, rollout.PER_ROBOT_FIELDS) if packed
                      else None)
                return jax.vmap(lambda d: physics_steps.mjx_steps(ev._mx, d, n_substeps, fused,
                                                                  pm))(ds)
            jax.block_until_ready(jax.jit(walk)(ds))
    return {fn.__name__: fc for fn, fc in physics_steps.warp_callables().items()}


def handler_lookup_seconds(fc, calls: int, rounds: int) -> list[float]:
    """Seconds per call of the handler's address reading and hashing over fake buffers."""
    from warp._src.jax.xla_ffi import XLA_FFI_Buffer

    ptr = ctypes.POINTER(XLA_FFI_Buffer)

    def frame(n: int, base: int):
        bufs = (XLA_FFI_Buffer * n)()
        for i, b in enumerate(bufs):
            b.data = base + 256 * i
        arr = (ptr * n)(*[ctypes.pointer(b) for b in bufs])
        return ctypes.cast(arr, ctypes.POINTER(ptr)), (bufs, arr)

    inputs, keep_in = frame(fc.num_inputs, 0x7F0000000000)
    outputs, keep_out = frame(fc.num_outputs, 0x7F1000000000)
    ai, ao = fc.array_input_indices, fc.array_output_indices

    def lookup():  # the lines of warp's ffi_callback, GraphMode.WARP
        ip = [inputs[i].contents.data for i in ai]
        op = [outputs[i].contents.data for i in ao]
        return hash((0, 1, *ip, *op))

    for _ in range(calls):
        lookup()
    out = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            lookup()
        out.append((time.perf_counter() - t0) / calls)
    del keep_in, keep_out
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--calls", type=int, default=200, help="calls per timed round (default 200)")
    p.add_argument("--rounds", type=int, default=20, help="timed rounds (default 20)")
    p.add_argument("--out", type=pathlib.Path, default=RESULTS, help=records.OUT_HELP)
    args = p.parse_args(argv)
    records.positive(p, calls=args.calls, rounds=args.rounds)
    records.out_folder(args.out)
    rows = []
    for name, fc in sorted(step_callables().items()):
        t = handler_lookup_seconds(fc, args.calls, args.rounds)
        rows.append({"shim": name, "inputs": fc.num_inputs, "outputs": fc.num_outputs,
                     "array_inputs": len(fc.array_input_indices),
                     "array_outputs": len(fc.array_output_indices),
                     "median_us": float(np.median(t) * 1e6), "best_us": float(min(t) * 1e6)})
        print(f"{name}: {rows[-1]['array_inputs']} + {rows[-1]['array_outputs']} array buffers, "
              f"address lookup {rows[-1]['median_us']:.0f} us a call (median; best "
              f"{rows[-1]['best_us']:.0f})")
    rec = records.record(f"cpu {platform.processor() or platform.machine()}",
                         python=platform.python_version(), rows=rows)
    records.write(args.out, records.stem("warp-ffi-handler", rec), rec)
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
