"""JAX's threefry random numbers lowered for the CPU without loops: the same bits, faster.

JAX lowers its ``threefry2x32`` hash on the CPU as a loop over five blocks of four rounds (to keep
compilation short), and on GPUs with the twenty rounds written out. XLA's CPU backend fuses the
written-out form into one vectorised loop; the looped one runs its rounds one array operation
at a time. Measured (``bayes-home bench``, README "Benchmarks"): a threefry block costs 6 ns in
batches of 2^20 against 18–33 ns looped, and an occupant-training chunk of 1024 learners about
half the CPU time. The numbers drawn are the same bits (tested against JAX's own lowering in
a subprocess that keeps it).

``bayes_home.home`` applies it at import. It is process-wide: JAX code run beside bayes-home
draws the same numbers with it, only faster. Set ``BAYES_HOME_LOOPED_THREEFRY=1`` before the
import to keep JAX's own CPU lowering.
"""

from __future__ import annotations

import os

from jax.extend.random import threefry2x32_p
from jax.interpreters import mlir

__all__ = ["OPT_OUT", "use_unrolled_threefry"]

OPT_OUT = "BAYES_HOME_LOOPED_THREEFRY"  # set to 1: keep JAX's looped CPU lowering


def use_unrolled_threefry() -> bool:
    """Lower ``threefry2x32`` on the CPU as JAX does on GPUs; False (nothing changed) when
    ``OPT_OUT`` is set or this JAX has no such lowering (its numbers stay the same either way)."""
    if os.environ.get(OPT_OUT, "") not in ("", "0"):
        return False
    try:  # JAX's own rule for GPUs (it also handles shard_map's manual axes)
        from jax._src.random.threefry2x32 import _threefry2x32_lowering_rule as rule
    except ImportError:
        return False
    mlir.register_lowering(threefry2x32_p, rule, platform="cpu")
    return True
