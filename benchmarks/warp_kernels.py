"""Per-kernel time of MuJoCo-Warp's physics for a walking population, outside JAX.

    python benchmarks/warp_kernels.py --worlds 12000 --out benchmarks/results

`profile_generation.py` says physics is 90 % of a generation; this says which of the physics
kernels take that time. The population is the benchmark workload (the paper's 5 cm/s gait with
every gene perturbed by 1 % of its Table VI range), driven open loop by the package's own
controller, stepped as `PopulationEvaluator` steps it: the evaluation model (no IMU;
--all-sensors: the full model), Warp buffers sized as there. After --warmup seconds
of walking (so feet lift and land and the contact set changes as in a generation), --ticks
control ticks are measured three ways:

* kernels: each launch's own time (CUDA activity timing on a GPU; on the CPU, the launch timed
  with a synchronisation either side), summed per kernel over the ticks;
* eager: the wall time of a tick's physics launched from Python, kernel by kernel (the
  controller and the upload of its controls excluded);
* graph (GPU only): the wall time of the same tick captured once as a CUDA graph and replayed,
  as MJX launches Warp from XLA; graph time minus kernel time is launch latency and idle GPU.

Each --variant then replays the same ticks, from the same state after the warm-up and with the
same controls, as CUDA graphs (on the CPU: eager steps) of a changed model: block sizes, solver
options, no cameras/lights; it reports the time against the unchanged model's and how far the
walk moved from the unchanged walk (0: the same physics).

Prints a markdown table (per tick: launches, microseconds, share) and writes
warp-kernels-<device>-<date>.json under --out.
"""

from __future__ import annotations

import os

# jax runs only the controller here, on the CPU: leave the GPU's memory to Warp
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import argparse
import collections
import copy
import dataclasses
import pathlib
import re
import sys
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_cpg import controller, markdown, population, robot, rollout, tables
import records  # benchmarks/ is the script's folder
from throughput import workload


def kernel_name(raw: str) -> str:
    """'_cfrc_backward_a1b2c3_cuda_kernel_forward', '_linesearch__locals__kernel' or CUDA
    activity timing's 'forward kernel _cfrc_backward' -> the Python kernel's name."""
    name = re.sub(r"^(forward|backward) kernel ", "", raw).split("__locals__")[0]
    name = re.sub(r"_cuda_kernel_(forward|backward)$", "", name)
    return re.sub(r"_[0-9a-f]{6,}$", "", name)


class LaunchCounter:
    """Wraps wp.launch / wp.launch_tiled: counts launches with work (a zero-size launch does
    nothing) per kernel; with `timed`, also times each (synchronising before and after)."""

    def __init__(self, wp):
        self.wp, self.timed, self.on = wp, False, False
        self.count, self.seconds = collections.Counter(), collections.Counter()
        for n in ("launch", "launch_tiled"):
            setattr(wp, n, self._wrap(getattr(wp, n)))

    def _wrap(self, launch):
        def wrapped(kernel, *args, **kwargs):
            dim = kwargs.get("dim", args[0] if args else None)
            if not self.on or (dim is not None and int(np.prod(dim)) == 0):
                return launch(kernel, *args, **kwargs)
            name = kernel_name(getattr(kernel, "key", str(kernel)))
            self.count[name] += 1
            if not self.timed:
                return launch(kernel, *args, **kwargs)
            self.wp.synchronize()
            t0 = time.perf_counter()
            out = launch(kernel, *args, **kwargs)
            self.wp.synchronize()
            self.seconds[name] += time.perf_counter() - t0
            return out
        return wrapped


OPTION_KEYS = ("iterations", "ls_iterations", "integrator")  # int fields of mjw.Option
VARIANT_HELP = ("a changed model, timed against the unchanged one: comma-separated KEY=N, KEY a "
                "BlockDim field (e.g. update_gradient_cholesky=32) or one of "
                f"{', '.join(OPTION_KEYS)} (integrator: 0 Euler, 3 implicitfast), or "
                "'frictionloss_off' or 'no_camlight' (what the lean model already leaves out: "
                "use them with --all-sensors); repeatable")


def parse_variant(spec: str, block_dim_fields) -> dict:
    """'update_gradient_cholesky=32,no_camlight' -> {'update_gradient_cholesky': 32,
    'no_camlight': True}; ValueError names what is wrong."""
    out = {}
    for item in filter(None, spec.split(",")):
        key, eq, value = item.partition("=")
        if key in ("frictionloss_off", "no_camlight") and not eq:
            out[key] = True
        elif key in OPTION_KEYS or key in block_dim_fields:
            if key == "integrator":
                if value not in {str(int(v)) for v in mujoco.mjtIntegrator.__members__.values()}:
                    raise ValueError(f"{item!r}: expected integrator=N, N a mjtIntegrator value "
                                     "(0 Euler, 1 RK4, 2 implicit, 3 implicitfast, 4 discrete)")
            elif not value.isdigit() or int(value) < 1:
                raise ValueError(f"{item!r}: expected {key}=N, N a positive integer")
            out[key] = int(value)
        else:
            raise ValueError(f"unknown key {key!r} (MuJoCo-Warp block sizes: "
                             f"{', '.join(sorted(block_dim_fields))})")
    if not out:
        raise ValueError("empty variant")
    return out


def variant_model(mjw, mw, changes: dict):
    """A shallow copy of MuJoCo-Warp model `mw` with `changes` (parse_variant) applied."""
    mv, opt = copy.copy(mw), copy.copy(mw.opt)
    mv.block_dim = dataclasses.replace(
        mw.block_dim, **{k: v for k, v in changes.items() if hasattr(mw.block_dim, k)})
    for key in OPTION_KEYS:
        if key in changes:
            setattr(opt, key, changes[key])
    if changes.get("frictionloss_off"):  # no joint has frictionloss: no rows either way
        opt.disableflags |= int(mjw.DisableBit.FRICTIONLOSS)
    if changes.get("no_camlight"):  # cameras and lights do not touch the dynamics
        mv.ncam = mv.nlight = 0
    mv.opt = opt
    return mv


def warp_arrays(obj, wp):
    """Every wp.array in a MuJoCo-Warp Data, nested dataclasses included."""
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        if isinstance(value, wp.array):
            yield value
        elif dataclasses.is_dataclass(value):
            yield from warp_arrays(value, wp)


def controls(genes: np.ndarray, scenario: rollout.Scenario, idx, stand_ctrl):
    """A jitted (controller state, tick) -> (controller state, ctrl (N, nu)) for the population:
    the walk's own controller tick (open loop: it reads no sensor), vmapped, at 5 cm/s."""
    kf, xi = tables.kf_xi_for_speed(5.0)
    inds = controller.Individual.build(genes, xi, kf)
    nu = len(idx.joint_of_actuator)
    blind = robot.Sensors(fsr=jnp.zeros(8), accel=None, gyro=None, encoders=jnp.zeros(nu),
                          corners_body=jnp.zeros((8, 3)))

    @jax.jit
    def step(state, k):
        def one(ind, s):
            s, ctrl, _ = controller.tick(ind, s, blind, k * scenario.control_dt, idx,
                                         scenario.feedback, scenario.control_dt, scenario.ramp_s)
            return s, ctrl
        return jax.vmap(one)(inds, state)

    state = jax.vmap(lambda ind: controller.init(ind, blind))(inds)
    return step, state


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=12000, help="robots stepped at once (default 12000)")
    p.add_argument("--warmup", type=float, default=2.0,
                   help="simulated seconds walked before measuring (default 2)")
    p.add_argument("--ticks", type=int, default=20, help="control ticks measured (default 20)")
    p.add_argument("--top", type=int, default=25, help="kernels listed in the table (default 25)")
    p.add_argument("--block-dim", action="append", default=[], metavar="NAME=N",
                   help="override one of MuJoCo-Warp's tiled-kernel block sizes (its BlockDim "
                        "fields, e.g. update_gradient_cholesky=32); repeatable")
    p.add_argument("--all-sensors", action="store_true",
                   help="the full model, with its IMU, cameras and lights (as "
                        "PopulationEvaluator(lean=False)): the A/B baseline")
    p.add_argument("--variant", action="append", default=[], metavar="KEY=N[,KEY=N]",
                   help=VARIANT_HELP)
    p.add_argument("--out", type=pathlib.Path, default=None, help="folder for the JSON record")
    args = p.parse_args()
    if args.worlds < 1 or args.ticks < 1 or args.warmup < 0:
        p.error("--worlds and --ticks must be positive, --warmup not negative")
    block_dim = {}
    for item in args.block_dim:
        name, _, value = item.partition("=")
        if not value.isdigit() or int(value) < 1:
            p.error(f"--block-dim {item!r}: expected NAME=N with N a positive integer")
        block_dim[name] = int(value)

    try:
        import warp as wp
    except ImportError:
        p.error("needs warp-lang: pip install -e '.[cuda]' on a GPU machine, or pip install "
                "warp-lang for its CPU device")
    from mujoco.mjx.third_party import mujoco_warp as mjw

    wp.config.quiet = True
    wp.init()
    counter = LaunchCounter(wp)
    scenario = rollout.Scenario()
    m = robot.load_model(lean=not args.all_sensors)  # PopulationEvaluator's model
    idx, n_sub = robot.RobotIndex.resolve(m), scenario.n_substeps(m)
    stand = robot.stand_data(m, idx)
    jax.config.update("jax_default_device", jax.devices("cpu")[0])
    ctrl_step, state = controls(workload(args.worlds), scenario, idx,
                                jnp.asarray(stand.ctrl, jnp.float32))
    device = wp.get_device()
    with wp.ScopedDevice(device):
        mw = mjw.put_model(m)
        mw.opt.warn_overflow = int(mw.opt.warn_overflow) & ~rollout.WARP_ITERATION_BITS  # as MJX
        for name, value in block_dim.items():
            if not hasattr(mw.block_dim, name):
                p.error(f"--block-dim: MuJoCo-Warp has no block size {name!r} "
                        f"(it has {', '.join(sorted(vars(mw.block_dim)))})")
            setattr(mw.block_dim, name, value)
        try:
            variants = [(spec, parse_variant(spec, vars(mw.block_dim))) for spec in args.variant]
        except ValueError as e:
            p.error(f"--variant: {e}")
        d = mjw.put_data(m, stand, nworld=args.worlds, naconmax=m.npair * args.worlds,
                         njmax=population.max_constraint_rows(m))

        def physics_tick(model=mw):
            for _ in range(n_sub):
                mjw.step(model, d)

        k = 0

        def next_controls():
            nonlocal state, k
            state, ctrl = ctrl_step(state, k)
            k += 1
            wp.copy(d.ctrl, wp.array(np.asarray(ctrl), dtype=float, device=device))

        def seconds_per_tick(tick) -> float:
            """Mean wall time of `tick()` over --ticks ticks, each after new controls (untimed)."""
            seconds = 0.0
            for _ in range(args.ticks):
                next_controls()
                wp.synchronize()
                t0 = time.perf_counter()
                tick()
                wp.synchronize()
                seconds += time.perf_counter() - t0
            return seconds / args.ticks

        for _ in range(int(round(args.warmup / scenario.control_dt))):
            next_controls()
            physics_tick()
        wp.synchronize()
        saved = ([wp.clone(a) for a in warp_arrays(d, wp)], state, k)

        def restore():
            nonlocal state, k
            for a, b in zip(warp_arrays(d, wp), saved[0]):
                wp.copy(a, b)
            _, state, k = saved

        def graph_walk(model):
            """(seconds per tick, final qpos) of --ticks ticks from the saved state, the physics
            of each tick one CUDA graph replay of `model`'s step (on the CPU: eager steps)."""
            restore()
            next_controls()
            physics_tick(model)  # compiles and loads the variant's kernels outside a capture
            restore()
            tick = lambda: physics_tick(model)  # noqa: E731
            if device.is_cuda:
                with wp.ScopedCapture() as capture:
                    tick()
                tick = lambda: wp.capture_launch(capture.graph)  # noqa: E731
            return seconds_per_tick(tick), d.qpos.numpy().copy()  # (a view on the CPU)

        counter.on = True  # launches per tick (and, on the CPU, each one's time)
        counter.timed = not device.is_cuda
        if device.is_cuda:
            wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
        eager_s = seconds_per_tick(physics_tick)  # the controller and controls' upload untimed
        kernel_s = collections.Counter(counter.seconds)
        if device.is_cuda:
            for r in wp.timing_end():
                kernel_s[kernel_name(r.name)] += r.elapsed / 1e3
        counter.on = False

        graph_s = None
        if device.is_cuda:  # one tick as a CUDA graph, replayed (controls held)
            with wp.ScopedCapture() as capture:
                physics_tick()
            wp.capture_launch(capture.graph)
            wp.synchronize()
            t0 = time.perf_counter()
            for _ in range(args.ticks):
                wp.capture_launch(capture.graph)
            wp.synchronize()
            graph_s = (time.perf_counter() - t0) / args.ticks
        overflow = int(np.bitwise_or.reduce(d.overflow.numpy().ravel())) & \
            rollout.WARP_BUFFER_OVERFLOW_BITS
        fell = float(np.mean(d.qpos.numpy()[:, 2] < 0.2))

        variant_rows = []
        if variants:
            base_s, base_qpos = graph_walk(mw)
            for spec, changes in variants:
                t, qpos = graph_walk(variant_model(mjw, mw, changes))
                variant_rows.append({"variant": spec, "graph_us_per_tick": t * 1e6,
                                     "speedup": base_s / t,
                                     "max_qpos_change": float(np.max(np.abs(qpos - base_qpos)))})
                print(f"variant {spec}: {t * 1e6:,.0f} us per tick (unchanged "
                      f"{base_s * 1e6:,.0f}), {base_s / t:.3f}x, walk moved by at most "
                      f"{variant_rows[-1]['max_qpos_change']:.2g}", flush=True)

    total = sum(kernel_s.values())
    rows = [{"kernel": name, "launches_per_tick": counter.count[name] / args.ticks,
             "us_per_tick": s / args.ticks * 1e6, "share": s / total}
            for name, s in kernel_s.most_common()]
    record = records.record(
        str(device.name if device.is_cuda else "cpu"), worlds=args.worlds, block_dim=block_dim,
        all_sensors=args.all_sensors,
        substeps_per_tick=n_sub, ticks=args.ticks,
        launches_per_tick=sum(counter.count.values()) / args.ticks,
        kernel_us_per_tick=total / args.ticks * 1e6, eager_us_per_tick=eager_s * 1e6,
        graph_us_per_tick=None if graph_s is None else graph_s * 1e6,
        fraction_fallen=fell, buffer_overflow_bits=overflow, rows=rows,
        variants=variant_rows)
    graph = "" if graph_s is None else f", as a CUDA graph {graph_s * 1e6:,.0f} us"
    print(f"{record['device']}, {args.worlds} worlds, {n_sub} substeps per tick"
          f"{', all sensors' if args.all_sensors else ''}"
          f"{''.join(f', {k}={v}' for k, v in block_dim.items())}: "
          f"{record['launches_per_tick']:.0f} launches, kernels {total / args.ticks * 1e6:,.0f} us, "
          f"eager {eager_s * 1e6:,.0f} us{graph} per tick; {fell:.0%} fallen"
          + (f"; BUFFER OVERFLOW bits {overflow:#x}" if overflow else ""))
    print(markdown.table(["kernel", "launches / tick", "us / tick", "share"],
                         [[r["kernel"], f"{r['launches_per_tick']:g}", f"{r['us_per_tick']:,.1f}",
                           f"{r['share']:.1%}"] for r in rows[:args.top]]))
    if args.out:
        records.write(args.out, records.stem("warp-kernels", record), record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
