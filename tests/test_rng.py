"""The counter-based random numbers: the Taichi functions equal their NumPy twins."""

import numpy as np
import taichi as ti

from taichi_ads import rng

N = 4096


def draw(seed, gen, gene, purpose, n_mod):
    h = ti.field(ti.u32, N)
    u = ti.field(ti.f32, N)
    k = ti.field(ti.i32, N)
    z = ti.field(ti.f32, N)

    @ti.kernel
    def fill(seed: ti.i32, gen: ti.i32, gene: ti.i32, purpose: ti.i32, n_mod: ti.i32):
        for i in range(N):
            h[i] = rng.hash_u32(seed, gen, i, gene, purpose)
            u[i] = rng.uniform(seed, gen, i, gene, purpose)
            k[i] = rng.randint(n_mod, seed, gen, i, gene, purpose)
            z[i] = rng.normal(seed, gen, i, gene, purpose)

    fill(seed, gen, gene, purpose, n_mod)
    return h.to_numpy(), u.to_numpy(), k.to_numpy(), z.to_numpy()


def test_taichi_and_numpy_twins_agree():
    i = np.arange(N)
    for seed, gen, gene, purpose, n_mod in [(0, 0, 0, rng.INIT, 7), (2**31 - 1, 999, 63, rng.CROSS, 4096)]:
        h, u, k, z = draw(seed, gen, gene, purpose, n_mod)
        assert np.array_equal(h, rng.np_hash_u32(seed, gen, i, gene, purpose))
        assert np.array_equal(u, rng.np_uniform(seed, gen, i, gene, purpose))
        assert np.array_equal(k, rng.np_randint(n_mod, seed, gen, i, gene, purpose))
        np.testing.assert_allclose(z, rng.np_normal(seed, gen, i, gene, purpose), atol=1e-5)


def test_draws_have_the_right_distribution():
    h, u, k, z = draw(5, 1, 2, rng.MUTATE_SIZE, 10)
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.02
    assert np.bincount(k, minlength=10).min() > N / 10 * 0.8
    assert abs(z.mean()) < 0.06 and abs(z.std() - 1.0) < 0.05


def test_each_key_part_changes_the_stream():
    base = rng.np_hash_u32(1, 2, np.arange(1000), 4, rng.CROSS)
    for args in [(2, 2, 4, rng.CROSS), (1, 3, 4, rng.CROSS), (1, 2, 5, rng.CROSS), (1, 2, 4, rng.MUTATE_DRAW)]:
        other = rng.np_hash_u32(args[0], args[1], np.arange(1000), args[2], args[3])
        assert (other == base).mean() < 0.01
