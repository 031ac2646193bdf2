"""Linear time-invariant models: transfer functions, state space, exact ZOH simulation.

A small core in the spirit of python-control: a :class:`TransferFunction` (SISO, real
polynomial coefficients, highest power first) converts to a :class:`StateSpace`, and
:func:`simulate_zoh` gives the *exact* response of a state-space model to a zero-order-hold
input (the matrix exponential of the augmented system, no integration error), returning a
:class:`Response` with named fields.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from models.errors import ParameterError
from models.validate import finite_array, positive, positive_int


@dataclass(frozen=True)
class TransferFunction:
    """G(s) = num(s) / den(s), coefficients highest power first.

    Attributes:
        num: numerator coefficients, shape (m+1,), with m <= n (proper).
        den: denominator coefficients, shape (n+1,), den[0] != 0.
    """

    num: np.ndarray
    den: np.ndarray

    def __post_init__(self) -> None:
        num = np.trim_zeros(finite_array("num", self.num, ndim=1), "f")
        den = np.trim_zeros(finite_array("den", self.den, ndim=1), "f")
        if den.size == 0:
            raise ParameterError("transfer function denominator must not be all zero")
        if num.size == 0:
            num = np.zeros(1)
        if num.size > den.size:
            raise ParameterError(
                f"transfer function must be proper: numerator degree {num.size - 1} > "
                f"denominator degree {den.size - 1}")
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)

    @property
    def order(self) -> int:
        """Degree of the denominator."""
        return self.den.size - 1

    def poles(self) -> np.ndarray:
        """Roots of the denominator, rad/s (complex)."""
        return np.roots(self.den)

    def zeros(self) -> np.ndarray:
        """Roots of the numerator, rad/s (complex)."""
        return np.roots(self.num) if self.num.size > 1 else np.zeros(0, complex)

    def dc_gain(self) -> float:
        """G(0)."""
        if self.den[-1] == 0:
            raise ParameterError("transfer function has a pole at s = 0: no DC gain")
        return float(self.num[-1] / self.den[-1])

    def __call__(self, s: complex | np.ndarray) -> complex | np.ndarray:
        """Evaluate G at complex frequency s."""
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def to_state_space(self) -> "StateSpace":
        """Controllable canonical realisation (exactly equivalent input-output map)."""
        n = self.order
        a = self.den / self.den[0]
        b = np.concatenate([np.zeros(n + 1 - self.num.size), self.num]) / self.den[0]
        if n == 0:
            return StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                              np.array([[b[0]]]))
        A = np.zeros((n, n))
        A[0, :] = -a[1:]
        A[1:, :-1] = np.eye(n - 1)
        B = np.zeros((n, 1))
        B[0, 0] = 1.0
        d = b[0]
        C = (b[1:] - d * a[1:]).reshape(1, n)
        return StateSpace(A, B, C, np.array([[d]]))


@dataclass(frozen=True)
class StateSpace:
    """ẋ = A x + B u, y = C x + D u (continuous time, single input).

    Attributes:
        A: (n, n). B: (n, 1). C: (p, n). D: (p, 1).
        output_names: optional names of the p outputs.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    output_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.asarray(self.A, float)) if np.size(self.A) else np.zeros((0, 0))
        n = A.shape[0]
        D = np.asarray(self.D, float)
        p = D.size                                  # single input: one D entry per output
        B = np.asarray(self.B, float).reshape(n, 1)
        C = np.asarray(self.C, float).reshape(p, n)
        D = D.reshape(p, 1)
        if A.shape != (n, n):
            raise ParameterError(f"A must be square, got shape {A.shape}")
        if self.output_names and len(self.output_names) != C.shape[0]:
            raise ParameterError(
                f"{len(self.output_names)} output names for {C.shape[0]} outputs")
        for k, v in (("A", A), ("B", B), ("C", C), ("D", D)):
            finite_array(k, v)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        """Eigenvalues of A, rad/s."""
        return np.linalg.eigvals(self.A)

    def discretize_zoh(self, T: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact ZOH discretisation: x[k+1] = Ad x[k] + Bd u[k] for sampling time T (s)."""
        T = positive("T", T, "s")
        n = self.n_states
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = self.A * T
        M[:n, n:] = self.B * T
        E = scipy.linalg.expm(M)
        return E[:n, :n], E[:n, n:]


@dataclass(frozen=True)
class Response:
    """A simulated response (python-control style).

    Attributes:
        time: (N,) s.
        outputs: (p, N) — row i is output i.
        states: (n, N).
        inputs: (N,) the held input value on [time[k], time[k+1]).
        output_names: names of the p outputs (may be empty).
    """

    time: np.ndarray
    outputs: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    output_names: tuple[str, ...] = ()

    def output(self, name: str) -> np.ndarray:
        """The output called ``name``, shape (N,)."""
        try:
            return self.outputs[self.output_names.index(name)]
        except ValueError:
            raise KeyError(f"no output {name!r}; outputs: {self.output_names}") from None


def simulate_zoh(sys: StateSpace | TransferFunction, u: np.ndarray, T: float,
                 x0: np.ndarray | None = None, substeps: int = 1) -> Response:
    """Exact response to a zero-order-hold input.

    Args:
        sys: the model.
        u: (N,) input samples; u[k] is held on [kT, (k+1)T).
        T: sampling time, s.
        x0: (n,) initial state (zeros if None).
        substeps: report the response ``substeps`` times per sample (still exact).

    Returns:
        :class:`Response` at t = j·T/substeps, j = 0 .. N·substeps - 1 ... plus the final
        instant N·T (so N·substeps + 1 points); the output at a sample instant uses the input
        held from that instant on (right limit, where D ≠ 0).
    """
    ss = sys.to_state_space() if isinstance(sys, TransferFunction) else sys
    u = finite_array("u", u, ndim=1)
    T = positive("T", T, "s")
    substeps = positive_int("substeps", substeps)
    n = ss.n_states
    x = np.zeros(n) if x0 is None else finite_array("x0", x0, ndim=1)
    if x.shape != (n,):
        raise ParameterError(f"x0 must have shape ({n},), got {x.shape}")
    h = T / substeps
    Ad, Bd = ss.discretize_zoh(h)
    uu = np.repeat(u, substeps)
    m = uu.size
    X = np.empty((n, m + 1))
    X[:, 0] = x
    bd = Bd[:, 0]
    for k in range(m):
        x = Ad @ x + bd * uu[k]
        X[:, k + 1] = x
    u_out = np.concatenate([uu, uu[-1:]]) if m else uu
    Y = ss.C @ X + ss.D @ u_out[None, :]
    t = np.arange(m + 1) * h
    return Response(t, Y, X, u_out, ss.output_names)
