"""A feed-forward network of eq. (6)-(7): sigmoid hidden layers, linear output with bias.

    z_0 = normalised input,  z_i = sigma(W_i z_{i-1} + b_i)  (i = 1 .. L-1),
    g_hat = W_L z_{L-1} + b_L                                 # eq. (7), (10)

Plain numpy, no ROS. Used by the neural Luenberger observers (online, one sample at a time,
:mod:`quad_observers.nn_observer`) and by offline training (batches, :func:`train`).
Layer l of the paper (1-based) is ``layers[l - 1]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def sigmoid(a):
    # Two-sided form: no overflow warning for large |a|.
    return np.where(a >= 0, 1.0 / (1.0 + np.exp(-np.abs(a))),
                    np.exp(-np.abs(a)) / (1.0 + np.exp(-np.abs(a))))


@dataclass
class Layer:
    W: np.ndarray          # (n_out, n_in)
    b: np.ndarray          # (n_out,)

    def copy(self) -> 'Layer':
        return Layer(self.W.copy(), self.b.copy())


class Network:
    """Weights of one network; forward and backward for one sample or a batch (rows)."""

    def __init__(self, layers: list[Layer]):
        if not layers:
            raise ValueError('a network needs at least an output layer')
        for prev, nxt in zip(layers, layers[1:]):
            if nxt.W.shape[1] != prev.W.shape[0]:
                raise ValueError(f'layer sizes do not chain: {prev.W.shape} then {nxt.W.shape}')
        for layer in layers:
            if layer.b.shape != (layer.W.shape[0],):
                raise ValueError(f'bias of shape {layer.b.shape} for weights {layer.W.shape}')
        self.layers = layers

    @classmethod
    def random(cls, sizes: list[int], rng: np.random.Generator, scale: float = 1.0) -> 'Network':
        """Small random weights (Glorot-uniform times scale), zero hidden biases."""
        layers = []
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            limit = scale * math.sqrt(6.0 / (n_in + n_out))
            layers.append(Layer(rng.uniform(-limit, limit, (n_out, n_in)), np.zeros(n_out)))
        return cls(layers)

    @property
    def sizes(self) -> list[int]:
        return [self.layers[0].W.shape[1]] + [layer.W.shape[0] for layer in self.layers]

    @property
    def parameter_count(self) -> int:
        return sum(layer.W.size + layer.b.size for layer in self.layers)

    def copy(self) -> 'Network':
        return Network([layer.copy() for layer in self.layers])

    def arrays(self) -> list[np.ndarray]:
        return [a for layer in self.layers for a in (layer.W, layer.b)]

    def is_finite(self) -> bool:
        return all(np.all(np.isfinite(a)) for a in self.arrays())

    def forward(self, z0):
        """Output and the activations [z_0, ..., z_{L-1}] (z0 one sample (n,) or rows (N, n))."""
        activations = [z0]
        z = z0
        for layer in self.layers[:-1]:
            z = sigmoid(z @ layer.W.T + layer.b)
            activations.append(z)
        out = self.layers[-1]
        return z @ out.W.T + out.b, activations

    def backward(self, activations, output_gradient):
        """dJ/dW_i, dJ/db_i for every layer, given dJ/d(output) (back-propagation, eq. 14-15).

        For rows, gradients are summed over the rows. sigma'(a) = z (1 - z).
        """
        grads = [None] * len(self.layers)
        delta = output_gradient
        for i in range(len(self.layers) - 1, -1, -1):
            z_in = activations[i]
            if delta.ndim == 1:
                grads[i] = (np.outer(delta, z_in), delta)
            else:
                grads[i] = (delta.T @ z_in, delta.sum(axis=0))
            if i:
                delta = (delta @ self.layers[i].W) * z_in * (1.0 - z_in)
        return grads


def train(network: Network, inputs: np.ndarray, targets: np.ndarray, *, epochs: int,
          batch_size: int, learning_rate: float, rng: np.random.Generator,
          validation: tuple[np.ndarray, np.ndarray] | None = None,
          weight_decay: float = 0.0) -> dict:
    """Offline back-propagation on the mean squared error, Adam steps, seeded mini-batches.

    inputs (N, n_in) and targets (N, n_out) are already normalised. Returns the loss history.
    Deterministic for a given rng state (fixed shuffles, fixed summation order).
    """
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    moments = [(np.zeros_like(a), np.zeros_like(a)) for a in network.arrays()]
    history = {'train': [], 'validation': []}
    n = len(inputs)
    step = 0
    for _ in range(epochs):
        order = rng.permutation(n)
        total = 0.0
        for start in range(0, n, batch_size):
            rows = order[start:start + batch_size]
            out, acts = network.forward(inputs[rows])
            residual = out - targets[rows]
            total += float(np.sum(residual * residual))
            grads = network.backward(acts, residual / len(rows))   # d(0.5 mean |r|^2)
            step += 1
            corr1, corr2 = 1.0 - beta1 ** step, 1.0 - beta2 ** step
            flat = [g for pair in grads for g in pair]
            for param, grad, (m, v) in zip(network.arrays(), flat, moments):
                if weight_decay and param.ndim == 2:
                    grad = grad + weight_decay * param
                m *= beta1
                m += (1.0 - beta1) * grad
                v *= beta2
                v += (1.0 - beta2) * grad * grad
                param -= learning_rate * (m / corr1) / (np.sqrt(v / corr2) + eps)
        history['train'].append(total / n)
        if validation is not None:
            history['validation'].append(mean_squared_error(network, *validation))
    return history


def mean_squared_error(network: Network, inputs, targets) -> float:
    out, _ = network.forward(inputs)
    return float(np.mean(np.sum((out - targets) ** 2, axis=1)))
