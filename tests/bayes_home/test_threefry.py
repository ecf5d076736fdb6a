"""The CPU's written-out threefry lowering: the hash's published test vectors, and the same bits
as JAX's own looped lowering for every kind of draw the occupants make (a subprocess keeps
JAX's lowering with ``BAYES_HOME_LOOPED_THREEFRY=1``)."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.extend.random import threefry_2x32

from bayes_home.home import UNROLLED_THREEFRY, step_draws
from bayes_home.occupants import training_disturbance
from bayes_home.threefry import OPT_OUT, use_unrolled_threefry

ROOT = Path(__file__).resolve().parents[2]  # the repository: the subprocess imports draws


def draws(n_keys: int = 300) -> dict[str, np.ndarray]:
    """Every kind of random number the occupants draw, for ``n_keys`` keys, by name: key splits,
    uniforms, Gumbel noise and integers, alone and as a training step's whole set (vmapped over
    keys, jitted, and unbatched)."""
    keys = jax.random.split(jax.random.key(7), n_keys)
    one_step = jax.jit(lambda key: step_draws(training_disturbance(key, 0.3)[0], 0.1))
    arrays = {
        "split": jax.random.key_data(jax.vmap(lambda k: jax.random.split(k, 3))(keys)),
        "uniform": jax.vmap(jax.random.uniform)(keys),
        "gumbel": jax.vmap(lambda k: jax.random.gumbel(k, (4,)))(keys),
        "randint": jax.vmap(lambda k: jax.random.randint(k, (), 0, 15))(keys),
        "push": jax.vmap(lambda k: training_disturbance(k, 0.3)[1])(keys),
        "unbatched": jax.random.gumbel(keys[0], (1000,)),
    }
    for i, leaf in enumerate(jax.tree.leaves(one_step(keys[1]))):
        arrays[f"step_{i}"] = leaf
    for i, leaf in enumerate(jax.tree.leaves(jax.jit(jax.vmap(one_step))(keys))):
        arrays[f"steps_{i}"] = leaf
    return {name: np.asarray(value) for name, value in arrays.items()}


def threefry_loops() -> bool:
    """Whether a compiled threefry draw holds a loop (JAX's own CPU lowering) or not (written
    out)."""
    draw = jax.jit(lambda key: jax.random.bits(key, (8,)))
    return "while" in draw.lower(jax.random.key(0)).compile().as_text()


def test_the_lowering_applies_on_import():
    assert UNROLLED_THREEFRY is True
    assert not threefry_loops()


@pytest.mark.parametrize(
    ("key", "count", "expected"),
    [  # Threefry-2x32 with 20 rounds, the known answers of Salmon et al. (Random123, SC'11)
        ((0x0, 0x0), (0x0, 0x0), (0x6B200159, 0x99BA4EFE)),
        ((0xFFFFFFFF, 0xFFFFFFFF), (0xFFFFFFFF, 0xFFFFFFFF), (0x1CB996FC, 0xBB002BE7)),
        ((0x13198A2E, 0x03707344), (0x243F6A88, 0x85A308D3), (0xC4923A9C, 0x483DF7A0)),
    ],
)
def test_threefry_gives_the_published_test_vectors(key, count, expected):
    keypair = tuple(jnp.uint32(word) for word in key)
    got = jax.jit(threefry_2x32)(keypair, jnp.asarray(count, jnp.uint32))
    assert [int(word) for word in got] == list(expected)


def test_the_draws_are_the_bits_of_jaxs_own_lowering(tmp_path):
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        import numpy as np
        from bayes_home.home import UNROLLED_THREEFRY
        from tests.bayes_home.test_threefry import draws, threefry_loops

        assert UNROLLED_THREEFRY is False and threefry_loops()
        np.savez(sys.argv[1], **draws())
        """
    )
    out = tmp_path / "looped.npz"
    env = {**os.environ, OPT_OUT: "1"}
    run = subprocess.run(
        [sys.executable, "-c", script, str(out)], env=env, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr[-3000:]
    looped, here = np.load(out), draws()
    assert sorted(looped.files) == sorted(here)
    for name, values in here.items():
        np.testing.assert_array_equal(values, looped[name], err_msg=name)


@pytest.mark.parametrize(("value", "applied"), [("1", False), ("yes", False), ("0", True)])
def test_the_opt_out_keeps_jaxs_lowering(monkeypatch, value, applied):
    monkeypatch.setenv(OPT_OUT, value)
    assert use_unrolled_threefry() is applied  # registering again changes nothing


def test_a_jax_without_the_written_out_rule_keeps_its_own(monkeypatch):
    monkeypatch.delenv(OPT_OUT, raising=False)
    monkeypatch.setitem(sys.modules, "jax._src.random.threefry2x32", None)  # import fails
    assert use_unrolled_threefry() is False
