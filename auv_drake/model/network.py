"""The paper's adaptive recurrent neural network (Eq. 6-12, 29) in plain numpy.

No Drake here: :class:`auv_drake.blocks.controller.AdaptiveRnnController` keeps these weights in its
discrete state, as one flat vector, and calls :class:`FlatRecurrentNetwork` once per sample. The
readable form of the same equations, one function per equation on
:class:`RecurrentNetworkWeights`, lives in ``tests/reference_network.py``; the tests check the flat
form against it bit for bit, and check it against finite differences and hand-written sums.

Network (paper Fig. 1, Eq. 6 and 8): ``num_inputs`` inputs ``x`` (the controller uses
``x = [psi, eta_dot_hat]``, 4 inputs), ``num_hidden`` recurrent hidden units, ``num_outputs``
linear outputs. Hidden unit j at sample N::

    Q_j(N) = S( sum_i alpha_ji x_i(N) + beta_j Q_j(N-1) + sum_k gamma_jk f_k(N-1) )
    f(N)   = W Q(N)                                            # Eq. 6, 8
    F_hat  = f(N) + Psi_hat                                    # Eq. 12

with the logistic ``S(z) = 1 / (1 + e^-z)``. Each hidden unit feeds back only its own previous
output (``beta`` is a vector, one self-feedback weight per hidden unit) and every previous network
output (``gamma``, the "semantic layer" of the paper).

Adaptation (Eq. 29), dimension-correct form, with ``Q' = Q (1 - Q)`` the logistic derivative at the
current sample and ``(.)`` elementwise products::

    W_dot     = -lam_W   s Q^T                         (num_outputs x num_hidden)
    alpha_dot = -lam_a   diag(Q') W^T s x^T            (num_hidden x num_inputs)
    beta_dot  = -lam_b   Q' (.) (W^T s) (.) Q(N-1)     (num_hidden,)
    gamma_dot = -lam_g   diag(Q') W^T s f(N-1)^T       (num_hidden x num_outputs)
    Psi_dot   = -lam_Psi (.) s                         (num_outputs,), lam_Psi diagonal

Which loss these descend. With ``e = etaR - eta`` and the command of Eq. 28-29, the sliding
variable obeys ``s_dot = -k s - (F - F_hat)`` (paper Eq. 33), so ``d/dt (s^T s / 2)`` contains the
term ``s^T F_hat``: every law above is exactly ``theta_dot = -lam * dL/dtheta`` for the
instantaneous loss ``L(theta) = s^T F_hat(theta) = s^T (W Q(theta) + Psi_hat)`` with ``s``,
``Q(N-1)`` and ``f(N-1)`` held fixed (``adaptation_loss`` in ``tests/reference_network.py``).
It is a truncated gradient: no
back-propagation through time. The signs agree with the Lyapunov argument (Eq. 30-35): when
``s < 0`` the vehicle is ahead of its reference, so ``F_hat`` must grow, and ``Psi_dot = -lam s``
and ``f_dot = W_dot Q = -lam_W s |Q|^2`` do that. ``tests/test_network.py`` checks every rate
against finite differences of ``L``.

Where the paper is garbled, and what we did:

* Eq. 29 writes ``beta_dot = -lam_b Q_beta W^T s Q(N-1)^T``, an outer product that would make
  ``beta`` a matrix; with one self-feedback weight per hidden unit (Eq. 6's ``beta_j Q_j(N-1)``) the
  gradient is the elementwise product above.
* ``Q_alpha``, ``Q_beta``, ``Q_gamma`` (the hidden-layer sensitivities of Eq. 10) are all
  ``diag(Q')`` for the logistic hidden layer.
* The last line of Eq. 29 reads ``h_dot = -lam_h s, Psi = h s``; we read it (with Eq. 11-12 and the
  gains of Eq. 37, ``lam_Psi = diag(5, 5, 15)``) as ``Psi_hat_dot = -lam_Psi s``.
* Eq. 37 writes ``lam_W = lam_a = lam_b = lam_g = diag(0.5, 0.5, 0.5)``: equal diagonal entries, so
  scalars here.
* The paper's input symbol for ``alpha`` is ``zeta`` (Eq. 10); Section IV says the 4 inputs are
  the heading and the observer's velocity estimate, which is what the controller feeds.

Initial weights: :func:`initial_weights` draws ``W, alpha, beta, gamma`` (in that order, each
row-major) uniformly from ``[low, high)`` (paper: "arbitrarily selected from [0, 0.5]") with
``numpy.random.default_rng(seed)``; ``Psi_hat`` starts at zero (the paper gives no initial value;
zero means no bias before any error has been seen). Same seed, same weights, bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Network sizes of the paper (Sec. IV): inputs [psi, eta_dot_hat], 6 hidden units, 3 outputs.
PAPER_NUM_INPUTS = 4
PAPER_NUM_HIDDEN = 6
PAPER_NUM_OUTPUTS = 3


def _float_array(value, name: str) -> np.ndarray:
    array = np.array(value, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"RecurrentNetworkWeights.{name} must be finite, got {array!r}")
    return array


@dataclasses.dataclass
class RecurrentNetworkWeights:
    """The adjustable parameters of the recurrent network (Eq. 6, 8, 12).

    Also used, with the same shapes, for their rates (``update_rates`` in
    ``tests/reference_network.py``).

    Fields (n_in inputs, n_h hidden units, n_out outputs; the paper has 4, 6, 3):
      W (n_out, n_h): output weights, ``f = W Q`` (Eq. 6).
      alpha (n_h, n_in): input weights.
      beta (n_h,): self-feedback weight of each hidden unit on its own previous output.
      gamma (n_h, n_out): feedback weights from the previous network output ``f(N-1)``.
      Psi_hat (n_out,): adaptive bias, ``F_hat = f + Psi_hat`` (Eq. 12), units of ``F``
        (m/s^2, m/s^2, rad/s^2 in the controller).

    The constructor copies every field into a float array and checks that the shapes agree.
    """

    W: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    Psi_hat: np.ndarray

    def __post_init__(self):
        self.W = _float_array(self.W, "W")
        self.alpha = _float_array(self.alpha, "alpha")
        self.beta = _float_array(self.beta, "beta")
        self.gamma = _float_array(self.gamma, "gamma")
        self.Psi_hat = _float_array(self.Psi_hat, "Psi_hat")
        if self.W.ndim != 2:
            raise ValueError(
                "RecurrentNetworkWeights.W must be 2-D (outputs x hidden), got shape "
                f"{self.W.shape}")
        n_out, n_h = self.W.shape
        if self.alpha.ndim != 2 or self.alpha.shape[0] != n_h:
            raise ValueError(
                f"RecurrentNetworkWeights.alpha must be ({n_h}, num_inputs) to match W "
                f"{self.W.shape}, got shape {self.alpha.shape}")
        expected = {
            "beta": (n_h,),
            "gamma": (n_h, n_out),
            "Psi_hat": (n_out,),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise ValueError(
                    f"RecurrentNetworkWeights.{name} must have shape {shape} to match W "
                    f"{self.W.shape}, got {getattr(self, name).shape}")

    @property
    def num_inputs(self) -> int:
        return self.alpha.shape[1]

    @property
    def num_hidden(self) -> int:
        return self.W.shape[1]

    @property
    def num_outputs(self) -> int:
        return self.W.shape[0]

    def copy(self) -> RecurrentNetworkWeights:
        return RecurrentNetworkWeights(
            self.W.copy(), self.alpha.copy(), self.beta.copy(), self.gamma.copy(),
            self.Psi_hat.copy())


@dataclasses.dataclass
class AdaptationGains:
    """Learning rates of Eq. 29 (paper values, Eq. 37: 0.5 each, lam_Psi = diag(5, 5, 15)).

    Fields:
      lambda_W, lambda_alpha, lambda_beta, lambda_gamma (float, >= 0): scalar rates of W, alpha,
        beta, gamma (the paper's diag(0.5, 0.5, 0.5) has equal entries).
      lambda_Psi (num_outputs,): diagonal of the rate matrix of Psi_hat.
    """

    lambda_W: float
    lambda_alpha: float
    lambda_beta: float
    lambda_gamma: float
    lambda_Psi: np.ndarray

    def __post_init__(self):
        self.lambda_Psi = np.array(self.lambda_Psi, dtype=float).reshape(-1)
        for name in ("lambda_W", "lambda_alpha", "lambda_beta", "lambda_gamma"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"AdaptationGains.{name} must be finite and >= 0, got {value!r}")
            setattr(self, name, value)
        if not (np.all(np.isfinite(self.lambda_Psi)) and np.all(self.lambda_Psi >= 0)):
            raise ValueError(
                f"AdaptationGains.lambda_Psi must be finite and >= 0, got {self.lambda_Psi!r}")


def logistic(z) -> np.ndarray:
    """S(z) = 1 / (1 + e^-z), elementwise, without overflow for large |z|."""
    z = np.asarray(z, dtype=float)
    t = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + t), t / (1.0 + t))


def initial_weights(seed: int, low: float = 0.0, high: float = 0.5,
                    num_inputs: int = PAPER_NUM_INPUTS, num_hidden: int = PAPER_NUM_HIDDEN,
                    num_outputs: int = PAPER_NUM_OUTPUTS) -> RecurrentNetworkWeights:
    """Seeded initial weights: W, alpha, beta, gamma ~ U[low, high), Psi_hat = 0.

    Drawn in the order W, alpha, beta, gamma from ``numpy.random.default_rng(seed)`` (paper
    Sec. IV: "arbitrarily selected from [0, 0.5]"). Psi_hat starts at zero: the paper gives no
    value, and zero is the estimate with no error seen yet.
    """
    if not low <= high:
        raise ValueError(f"initial_weights: low must be <= high, got low={low!r}, high={high!r}")
    for name, value in (("num_inputs", num_inputs), ("num_hidden", num_hidden),
                        ("num_outputs", num_outputs)):
        if value < 1:
            raise ValueError(f"initial_weights: {name} must be >= 1, got {value!r}")
    rng = np.random.default_rng(seed)
    W = rng.uniform(low, high, size=(num_outputs, num_hidden))
    alpha = rng.uniform(low, high, size=(num_hidden, num_inputs))
    beta = rng.uniform(low, high, size=num_hidden)
    gamma = rng.uniform(low, high, size=(num_hidden, num_outputs))
    return RecurrentNetworkWeights(W, alpha, beta, gamma, np.zeros(num_outputs))


def _vector(value, size: int, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (size,):
        raise ValueError(f"{name} must have {size} entries, got {array.shape[0]}")
    return array


def weight_shapes(num_inputs: int = PAPER_NUM_INPUTS, num_hidden: int = PAPER_NUM_HIDDEN,
                  num_outputs: int = PAPER_NUM_OUTPUTS) -> list:
    """Shapes of W, alpha, beta, gamma, Psi_hat: the order of :func:`weights_to_vector`."""
    return [(num_outputs, num_hidden), (num_hidden, num_inputs), (num_hidden,),
            (num_hidden, num_outputs), (num_outputs,)]


def weight_vector_size(num_inputs: int = PAPER_NUM_INPUTS, num_hidden: int = PAPER_NUM_HIDDEN,
                       num_outputs: int = PAPER_NUM_OUTPUTS) -> int:
    """Length of :func:`weights_to_vector` (69 for the paper's 4-6-3 network)."""
    return sum(int(np.prod(shape))
               for shape in weight_shapes(num_inputs, num_hidden, num_outputs))


def weights_to_vector(weights: RecurrentNetworkWeights) -> np.ndarray:
    """Concatenate W, alpha, beta, gamma, Psi_hat (each row-major) into one vector."""
    return np.concatenate([weights.W.ravel(), weights.alpha.ravel(), weights.beta,
                           weights.gamma.ravel(), weights.Psi_hat])


def weights_from_vector(vector, num_inputs: int = PAPER_NUM_INPUTS,
                        num_hidden: int = PAPER_NUM_HIDDEN,
                        num_outputs: int = PAPER_NUM_OUTPUTS) -> RecurrentNetworkWeights:
    """Inverse of :func:`weights_to_vector` for the given network sizes."""
    vector = np.asarray(vector, dtype=float).reshape(-1)
    size = weight_vector_size(num_inputs, num_hidden, num_outputs)
    if vector.shape != (size,):
        raise ValueError(
            f"weights_from_vector: a {num_inputs}-{num_hidden}-{num_outputs} network has {size} "
            f"weights, got a vector of {vector.shape[0]}")
    shapes = weight_shapes(num_inputs, num_hidden, num_outputs)
    parts = []
    start = 0
    for shape in shapes:
        count = int(np.prod(shape))
        parts.append(vector[start:start + count].reshape(shape).copy())
        start += count
    return RecurrentNetworkWeights(*parts)


class FlatRecurrentNetwork:
    """The network (Eq. 6, 8) and its adaptation (Eq. 29, one explicit-Euler step) on the flat
    weight vector of :func:`weights_to_vector`.

    The controller calls these once per sample (100 times a simulated second): they slice views
    of the vector instead of building and validating a :class:`RecurrentNetworkWeights` three
    times per sample. The numbers are bit for bit those of the readable reference
    (``forward``, ``update_rates``, ``apply_update`` in ``tests/reference_network.py``;
    ``tests/test_network.py`` checks it). Inputs are float arrays of the right sizes (not checked
    here: the callers own them).
    """

    def __init__(self, num_inputs: int, num_hidden: int, num_outputs: int,
                 gains: AdaptationGains):
        self.num_inputs, self.num_hidden, self.num_outputs = num_inputs, num_hidden, num_outputs
        self.size = weight_vector_size(num_inputs, num_hidden, num_outputs)
        self.gains = gains
        self.lambda_Psi = _vector(gains.lambda_Psi, num_outputs, "AdaptationGains.lambda_Psi")
        self._slices = []
        start = 0
        for shape in weight_shapes(num_inputs, num_hidden, num_outputs):
            count = int(np.prod(shape))
            self._slices.append((start, start + count, shape))
            start += count

    def views(self, vector: np.ndarray):
        """(W, alpha, beta, gamma, Psi_hat) as views of ``vector`` (no copies). A batch of
        vectors, shape (N, size), gives views of shapes (N, n_out, n_h), (N, n_h, n_in), ..."""
        if vector.ndim == 1:
            return tuple(vector[start:stop].reshape(shape)
                         for start, stop, shape in self._slices)
        leading = vector.shape[:-1]
        return tuple(vector[..., start:stop].reshape(leading + shape)
                     for start, stop, shape in self._slices)

    def forward(self, vector, x, Q_prev, f_prev, views=None):
        """(Q(N), f(N)) with ``Q = S(alpha x + beta (.) Q(N-1) + gamma f(N-1))`` and
        ``f = W Q`` (Eq. 6, 8); ``views``: ``self.views(vector)`` if the caller has it already.
        Broadcasts over a batch: ``vector`` (B, size), ``x`` (B, n_in), ... give (B, n_h), (B,
        n_out)."""
        W, alpha, beta, gamma, _ = views or self.views(vector)
        if vector.ndim == 1:
            Q = logistic(alpha @ x + beta * Q_prev + gamma @ f_prev)
            return Q, W @ Q
        Q = logistic(np.einsum("...ij,...j->...i", alpha, x) + beta * Q_prev
                     + np.einsum("...ij,...j->...i", gamma, f_prev))
        return Q, np.einsum("...ij,...j->...i", W, Q)

    def next_weights(self, vector, s, x, Q, Q_prev, f_prev, dt, views=None) -> np.ndarray:
        """The weight vector after one explicit-Euler step of Eq. 29, ``theta + dt * theta_dot``,
        as a new vector (the rates of the module docstring, with ``Q`` from :meth:`forward`).

        Each rate is written into its slice of one buffer: ``np.outer(a, b)`` is
        ``a[:, None] * b`` (for a batch ``einsum("...i,...j->...ij")``, the same products,
        written into the strided slices faster than a broadcast product), and the in-place
        scalings are the same IEEE products and sums (multiplication and addition are
        commutative), so every entry equals
        ``weights + dt * rates`` of the readable reference in ``tests/reference_network.py``.
        Broadcasts over a batch (every argument with a leading axis of the vehicles).
        """
        W = (views or self.views(vector))[0]
        gains = self.gains
        if vector.ndim == 1:
            back_propagated = W.T @ s
        else:
            back_propagated = np.einsum("...ji,...j->...i", W, s)
        hidden_sensitivity = Q * (1.0 - Q) * back_propagated
        rates = np.empty(vector.shape)
        (W_rate, alpha_rate, beta_rate, gamma_rate, Psi_rate) = self.views(rates)
        if vector.ndim == 1:
            np.multiply(s[:, None], Q[None, :], out=W_rate)
            np.multiply(hidden_sensitivity[:, None], x[None, :], out=alpha_rate)
            np.multiply(hidden_sensitivity[:, None], f_prev[None, :], out=gamma_rate)
        else:  # a batch: the same products (einsum is faster than broadcasting into views)
            np.einsum("...i,...j->...ij", s, Q, out=W_rate)
            np.einsum("...i,...j->...ij", hidden_sensitivity, x, out=alpha_rate)
            np.einsum("...i,...j->...ij", hidden_sensitivity, f_prev, out=gamma_rate)
        W_rate *= -gains.lambda_W  # Eq. 29
        alpha_rate *= -gains.lambda_alpha  # Eq. 29
        np.multiply(-gains.lambda_beta * hidden_sensitivity, Q_prev, out=beta_rate)  # Eq. 29
        gamma_rate *= -gains.lambda_gamma  # Eq. 29
        np.multiply(-self.lambda_Psi, s, out=Psi_rate)  # Eq. 29
        rates *= dt
        rates += vector
        return rates
