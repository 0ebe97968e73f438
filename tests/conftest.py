import os

# XLA's CPU backend optimisation off in every test process and the subprocesses they start (set
# before jax starts its backend): the suite's MJX-JAX walks are compile-bound, and they compile
# in about two thirds of the time (the suite on 2 cores: 641 -> 485 s, benchmarks/NOTES.md 46).
# Each test compares walks compiled with the same flags; at this level the metrics of a
# compacted MJX-Warp walk can round 1 ulp away from the whole walk's (test_compaction.py).
os.environ["XLA_FLAGS"] = " ".join(
    [os.environ.get("XLA_FLAGS", ""), "--xla_backend_optimization_level=0"]).strip()

import mjx_cpg  # noqa: E402, F401  (chooses the headless OpenGL backend before any test imports mujoco)

# The files that take longest first: pytest-xdist hands whole files (--dist loadfile) to the
# workers in collection order (--no-loadscope-reorder: by default it puts the files with the most
# tests first, and test_sharding's three long ones came last), so that no long file runs alone
# at the end while the other worker idles. Measured on a 2-core CPU (seconds of test time each: test_sharding about 225, the others
# 80-150); the rest keep their order after these.
LONGEST_FIRST = ("test_sharding.py", "test_population.py", "test_feedback.py",
                 "test_gains_search.py", "test_compaction.py", "test_closed_loop.py",
                 "test_world.py", "test_experiments.py", "test_rollout.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: in-file order kept
