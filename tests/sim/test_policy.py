"""The MLP forward pass against a NumPy reading of the same genome layout."""

import numpy as np
import pytest
import taichi as ti

from taichi_ads.sim.policy import PolicyFields, genome_size, layer_offsets, np_forward, stable_tanh

from .. import sim_helpers as H

N_CARS = 16


@ti.data_oriented
class ForwardProbe:
    """Runs PolicyFields.forward for N_CARS cars on given inputs and genomes."""

    def __init__(self, cfg):
        self.policy = PolicyFields(cfg, N_CARS)
        n_in = self.policy.n_inputs
        self.inputs = ti.field(ti.f32, shape=(N_CARS, n_in))  # (n_cars, n_inputs) network inputs
        self.genomes = ti.field(ti.f32, shape=(N_CARS, self.policy.n_weights))  # (n_cars, n_weights) genomes
        self.out = ti.field(ti.f32, shape=(N_CARS, 2))  # (n_cars, 2) steer, accelerate

    @ti.kernel
    def _run(self):
        for i in range(N_CARS):
            for k in range(self.policy.n_inputs):
                self.policy.set_input(i, k, self.inputs[i, k])
            s, a = self.policy.forward(self.genomes, i)
            self.out[i, 0], self.out[i, 1] = s, a

    def run(self, inputs, genomes):
        self.inputs.from_numpy(inputs.astype(np.float32))
        self.genomes.from_numpy(genomes.astype(np.float32))
        self._run()
        return self.out.to_numpy()


@pytest.mark.parametrize(
    "hidden,width,activation,bias,navigator",
    [
        (0, 6, "tanh", 1.0, False),
        (1, 4, "tanh", 0.5, True),
        (3, 6, "tanh", 1.0, False),
        (3, 5, "relu", -2.0, True),
    ],
)
def test_forward_matches_numpy_reference(hidden, width, activation, bias, navigator):
    cfg = H.cfg(
        network={"hidden_layers": hidden, "neurons_per_layer": width, "activation": activation, "bias": bias},
        navigator=navigator,
    )
    probe = ForwardProbe(cfg)
    sizes = cfg.layer_sizes
    rng = np.random.default_rng(hidden * 10 + width)
    genomes = rng.uniform(-1.0, 1.0, (N_CARS, genome_size(sizes))).astype(np.float32)
    inputs = rng.uniform(-1.5, 1.5, (N_CARS, sizes[0])).astype(np.float32)
    got = probe.run(inputs, genomes)
    want = np.array([np_forward(g, x, sizes, bias, activation) for g, x in zip(genomes, inputs)])
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    assert np.abs(want).max() > 0.1  # not a trivially zero network


def test_bias_weight_sits_after_each_neurons_input_weights():
    """A 2-input, no-hidden net: steer neuron = tanh(w0 x0 + w1 x1 + bias w2); accel uses w3..w5."""
    cfg = H.cfg(network={"hidden_layers": 0, "bias": 1.0}, sensors={"count": 1})
    probe = ForwardProbe(cfg)
    g = np.zeros((N_CARS, 6), np.float32)
    g[:, 2] = 0.5  # steer bias weight
    g[:, 3] = 0.25  # accel weight of input 0
    x = np.tile(np.array([[2.0, 7.0]], np.float32), (N_CARS, 1))
    got = probe.run(x, g)
    np.testing.assert_allclose(got[0], [np.tanh(0.5), np.tanh(0.5)], atol=1e-6)


def test_tanh_is_finite_and_saturated_for_huge_inputs():
    xs = np.array([1e6, -1e6, 1e30, -1e30, 0.0, 20.0, 0.3], np.float32)
    inp = ti.field(ti.f32, shape=len(xs))
    out = ti.field(ti.f32, shape=len(xs))
    inp.from_numpy(xs)
    n = len(xs)

    @ti.kernel
    def run():
        for k in range(n):
            out[k] = stable_tanh(inp[k])

    run()
    y = out.to_numpy()
    assert np.all(np.isfinite(y))
    np.testing.assert_allclose(y, np.tanh(xs.astype(np.float64)), atol=1e-6)
    assert y[0] == 1.0 and y[1] == -1.0


def test_huge_weights_give_finite_outputs():
    cfg = H.cfg()
    probe = ForwardProbe(cfg)
    g = np.random.default_rng(0).uniform(-1e6, 1e6, (N_CARS, genome_size(cfg.layer_sizes)))
    out = probe.run(np.full((N_CARS, cfg.n_inputs), 1e3), g)
    assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1.0)


def test_genome_size_formula():
    assert genome_size((6, 2)) == 14
    assert genome_size((6, 6, 6, 6, 2)) == 7 * 6 * 3 + 7 * 2
    assert genome_size((9, 4, 2)) == 10 * 4 + 5 * 2
    assert layer_offsets((6, 6, 6, 6, 2)) == [0, 42, 84, 126]
    cfg = H.cfg(navigator=True)
    assert PolicyFields(cfg, 1).n_weights == genome_size((cfg.n_inputs, 6, 6, 6, 2)) == 10 * 6 + 7 * 6 * 2 + 7 * 2
