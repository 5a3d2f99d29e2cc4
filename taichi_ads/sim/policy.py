"""`PolicyFields`: the one definition of the genome layout and the MLP forward pass.

Genome layout (flat, f32): layers in order; within a layer, neurons in order; per neuron the
weights of its inputs in input order, then its bias weight. A neuron computes
act(sum_j in_j * w_j + bias * w_bias) with bias = cfg.network.bias; hidden layers use
cfg.network.activation, the output layer (steer, accelerate) always tanh.
Layer widths are fixed at construction and unrolled. Imports only `config`.
"""

from collections.abc import Sequence

import numpy as np
import taichi as ti

from ..config import RunConfig

TANH_CLAMP = 20.0  # tanh(20) == 1 in f32; clamping keeps exp finite for any input


def genome_size(layer_sizes: Sequence[int]) -> int:
    """Weights in a genome: sum over layers of (inputs + 1 bias) * outputs."""
    return int(sum((a + 1) * b for a, b in zip(layer_sizes[:-1], layer_sizes[1:])))


def layer_offsets(layer_sizes: Sequence[int]) -> list[int]:
    """Index of each layer's first weight in the genome."""
    out, o = [], 0
    for a, b in zip(layer_sizes[:-1], layer_sizes[1:]):
        out.append(o)
        o += (a + 1) * b
    return out


def np_forward(
    genome: np.ndarray, inputs: np.ndarray, layer_sizes: Sequence[int], bias: float = 1.0, activation: str = "tanh"
) -> np.ndarray:
    """NumPy reference of the forward pass for one genome (float64)."""
    x = np.asarray(inputs, np.float64)
    g = np.asarray(genome, np.float64)
    n_layers = len(layer_sizes) - 1
    for layer, (o, (a, b)) in enumerate(zip(layer_offsets(layer_sizes), zip(layer_sizes[:-1], layer_sizes[1:]))):
        w = g[o : o + (a + 1) * b].reshape(b, a + 1)
        s = w[:, :a] @ x + bias * w[:, a]
        x = np.tanh(s) if (layer == n_layers - 1 or activation == "tanh") else np.maximum(s, 0.0)
    return x


@ti.func
def stable_tanh(x):
    """tanh that is finite for every finite or infinite input (never NaN for |x| huge)."""
    c = ti.min(ti.max(x, -TANH_CLAMP), TANH_CLAMP)
    e = ti.exp(2.0 * c)
    return 1.0 - 2.0 / (e + 1.0)


@ti.data_oriented
class PolicyFields:
    """Per-car scratch activations for the forward pass of one genome row per car."""

    def __init__(self, cfg: RunConfig, n_cars: int):
        self.layer_sizes = tuple(int(s) for s in cfg.layer_sizes)
        self.n_inputs = self.layer_sizes[0]
        self.n_weights = genome_size(self.layer_sizes)
        self.offsets = layer_offsets(self.layer_sizes)
        self.bias = float(cfg.network.bias)
        self.relu = cfg.network.activation == "relu"
        self.n_cars = n_cars
        width = max(self.layer_sizes)
        self.act_a = ti.field(ti.f32, shape=(n_cars, width))  # (n_cars, max width) f32 layer activations [-]
        self.act_b = ti.field(ti.f32, shape=(n_cars, width))  # (n_cars, max width) f32 layer activations [-]

    @ti.func
    def set_input(self, i, k, value):
        """Input k of car i for the next forward pass."""
        self.act_a[i, k] = value

    @ti.func
    def _activate(self, s, is_output: ti.template()):
        out = 0.0
        if ti.static(is_output or not self.relu):
            out = stable_tanh(s)
        else:
            out = ti.max(s, 0.0)
        return out

    @ti.func
    def forward(self, genomes: ti.template(), i):
        """(steer, accelerate) in [-1, 1] of car i driven by genome row i; inputs via set_input."""
        bufs = ti.static([self.act_a, self.act_b])
        n_layers = ti.static(len(self.layer_sizes) - 1)
        for layer in ti.static(range(n_layers)):
            src = ti.static(bufs[layer % 2])
            dst = ti.static(bufs[(layer + 1) % 2])
            n_in = ti.static(self.layer_sizes[layer])
            n_out = ti.static(self.layer_sizes[layer + 1])
            off = ti.static(self.offsets[layer])
            # loops, not unrolled: unrolling a 3 x 6 net ran ~10 % faster but compiled ~3 s longer
            for o in range(n_out):
                base = off + o * (n_in + 1)
                s = self.bias * genomes[i, base + n_in]
                for j in range(n_in):
                    s += src[i, j] * genomes[i, base + j]
                dst[i, o] = self._activate(s, layer == n_layers - 1)
        out = ti.static(bufs[n_layers % 2])
        return out[i, 0], out[i, 1]
