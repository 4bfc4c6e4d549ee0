"""Systems for the MPC written in CasADi, and the protocol a Python system follows.

A Python system gives ``f(x, u) -> x⁺`` (n,) and ``jacobians(x, u) -> (A (n, n), B (n, m))``;
optionally ``nx``/``nu``, ``is_affine`` (True: f is affine, the MPC solves one QP),
``hessian(x, u, lam) -> Σᵣ lamᵣ ∇²fᵣ`` over (x, u) ((n+m, n+m)) for exact curvature, and the
horizon-at-once forms that the MPC then calls once per SQP iteration
instead of once per stage:

* ``f_batch(X, U) -> (N, n)`` for X (N, n), U (N, m);
* ``jacobians_batch(X, U) -> (A (N, n, n), B (N, n, m))``;
* ``hessian_batch(X, U, LAM) -> (N, n+m, n+m)``;
* ``derivatives_batch(X, U, LAM) -> (A, B, H)``: the Jacobians and Hessians in one call (what
  an SQP iteration needs; preferred over the two separate calls where both exist);
* ``rollout(x0, U) -> (N+1, n)``.

Every returned shape is checked; a wrong one raises :class:`~etmpc.InvalidArgumentError`
naming the method and the expected shape. An exception raised in your code reaches you
unchanged, with a note saying which method raised it. A point is never evaluated twice in a row
(equal consecutive stages, as in a cold start, are evaluated once). :class:`CasadiSystem`
implements all of them from CasADi expressions.

Examples
--------
A double integrator written by hand (``is_affine`` lets the MPC solve it with one QP):

>>> import numpy as np, etmpc
>>> class DoubleIntegrator:
...     nx, nu, dt, is_affine = 2, 1, 0.1, True
...     A = np.array([[1.0, 0.1], [0.0, 1.0]])
...     B = np.array([[0.005], [0.1]])
...     def f(self, x, u):
...         return self.A @ x + self.B @ u
...     def jacobians(self, x, u):
...         return self.A, self.B
>>> mpc = etmpc.MPC(DoubleIntegrator(), horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])
>>> sol = mpc.solve([1.0, 0.0], reference=[0.0, 0.0])
>>> sol.status, sol.iterations, sol.states.shape
(<Status.CONVERGED: 'converged'>, 1, (11, 2))
"""

from __future__ import annotations

import threading

import numpy as np

from ._arrays import to_float
from .errors import InvalidArgumentError

_METHODS = ("rk4", "euler")


def _casadi():
    try:
        import casadi
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(
            "etmpc.CasadiSystem needs CasADi: pip install 'etmpc[casadi]' (or pip install casadi)"
        ) from None
    return casadi


def _check_symbols(ca, x, u):
    """x and u: columns of CasADi symbols of one kind (both SX or both MX)."""
    for arg, sym in (("x", x), ("u", u)):
        if not isinstance(sym, (ca.SX, ca.MX)) or not sym.is_valid_input():
            raise InvalidArgumentError(
                f"{arg}: must be a CasADi SX or MX symbol (e.g. ca.SX.sym('{arg}', n)), got {type(sym).__name__}"
            )
        if sym.shape[1] != 1 or sym.shape[0] < 1:
            raise InvalidArgumentError(f"{arg}: must be a column of symbols, got shape {sym.shape}")
    if type(x) is not type(u):
        raise InvalidArgumentError(f"u: must be a {type(x).__name__} symbol like x, got {type(u).__name__}")


# Operations that are piecewise (constant, linear or smooth between kinks or jumps): their
# symbolic Jacobian is constant or zero on each piece, so a Jacobian free of (x, u) does not make
# the expression affine.
_PIECEWISE_OPS = (
    "OP_SIGN",
    "OP_IF_ELSE_ZERO",
    "OP_FABS",
    "OP_FMIN",
    "OP_FMAX",
    "OP_FLOOR",
    "OP_CEIL",
    "OP_FMOD",
    "OP_REMAINDER",
    "OP_COPYSIGN",
    "OP_EQ",
    "OP_NE",
    "OP_LT",
    "OP_LE",
    "OP_NOT",
    "OP_AND",
    "OP_OR",
    "OP_MMIN",
    "OP_MMAX",
    "OP_NORM1",
    "OP_NORMINF",
    "OP_LOW",
    "OP_FIND",
    "OP_BSPLINE",
    "OP_CONVEXIFY",
    # calls into functions that could not be expanded: not looked into, so not taken as affine
    "OP_CALL",
    "OP_MAP",
)


def _has_piecewise(ca, x, u, x_next) -> bool:
    """Whether the expression x_next(x, u) evaluates a piecewise operation (sign, if_else,
    fabs, fmin/fmax, floor, comparisons, ...) or a call that cannot be looked into."""
    codes = {getattr(ca, name) for name in _PIECEWISE_OPS if hasattr(ca, name)}
    fn = ca.Function("is_affine", [x, u], [x_next])
    if fn.is_a("MXFunction"):
        try:
            fn = fn.expand()  # the MX graph as scalar operations, calls inlined
        except RuntimeError:
            pass  # an operation SX has no form of: its MX instructions are scanned (a call counts)
    return any(fn.instruction_id(k) in codes for k in range(fn.n_instructions()))


def _remove_jit_dir(owner, path: str) -> None:
    """Removes a jit build folder; where a loaded library cannot be deleted (Windows), when
    ``owner`` is collected or the interpreter exits."""
    import shutil

    try:
        shutil.rmtree(path)
    except OSError:
        import weakref

        weakref.finalize(owner, shutil.rmtree, path, True)


class _Evaluator:
    """A CasADi function called through its buffer: the arguments are copied into arrays made once
    and the results read from others, without the DM conversions of a plain call (about 50 µs a
    call; f over 20 cart-pole stages took 148 µs, through the buffer 25 µs). A buffer writes only
    a result's nonzeros, so sparse results are made dense first. One call at a time (a lock): the
    arrays are shared.

    The MPC's core evaluates through the same buffers without this call: it writes ``args`` and
    reads ``results`` (column-major arrays, so a mapped argument (n, N) holds the (N, n) stages
    row by row) around ``trigger()``, holding ``lock`` (see :meth:`CasadiSystem._stage_evaluators`)."""

    def __init__(self, ca, fun):
        if any(not fun.sparsity_out(i).is_dense() for i in range(fun.n_out())):
            ins = fun.mx_in()
            fun = ca.Function(f"{fun.name()}_dense", ins, [ca.densify(o) for o in fun.call(ins)])
        self.args = [np.zeros(fun.size_in(i), order="F") for i in range(fun.n_in())]
        self.results = [np.zeros(fun.size_out(i), order="F") for i in range(fun.n_out())]
        self._buffer, self.trigger = fun.buffer()
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a.reshape(-1, order="F")))
        for i, r in enumerate(self.results):
            self._buffer.set_res(i, memoryview(r.reshape(-1, order="F")))
        self.lock = threading.Lock()

    def __call__(self, *args) -> list[np.ndarray]:
        with self.lock:
            for dst, src in zip(self.args, args):
                dst[...] = np.reshape(src, dst.shape)
            self.trigger()
            return [r.copy() for r in self.results]


class CasadiSystem:
    """x⁺ = f(x, u) from CasADi symbols: ``CasadiSystem(x, u, x_next)`` for a discrete-time
    model, :meth:`from_ode` for a continuous-time one.

    CasADi supplies the exact Jacobians and the Hessian of λᵀf, and evaluates a whole horizon in
    one call (``Function.map``), so that an SQP iteration costs one call into CasADi
    (:meth:`derivatives_batch`) whatever the horizon. casadi is an optional dependency
    (``pip install 'etmpc[casadi]'``), imported when a CasadiSystem is made.

    Parameters
    ----------
    x : casadi.SX or casadi.MX, shape (n, 1)
        The state symbols (``ca.SX.sym("x", n)``).
    u : casadi.SX or casadi.MX, shape (m, 1)
        The input symbols, of the same kind as ``x``.
    x_next : casadi expression, shape (n, 1)
        x⁺ as an expression of ``x`` and ``u`` only (parameters must be numbers).
    name : str, default "f"
        The name of the CasADi functions (in CasADi's messages).
    jit : bool, default False
        Compile the functions to machine code with the system's C compiler (CasADi's "shell"
        compiler, ``-O2``; one to several seconds per system at construction, growing with the
        model). For models with large expressions (an RK4 step's Hessian) evaluations are then
        several times faster than CasADi's virtual machine.

    Raises
    ------
    InvalidArgumentError
        Symbols that are not columns of one kind, an ``x_next`` of the wrong shape or depending on
        other symbols, or a failed compilation (``jit``).
    ImportError
        casadi is not installed.

    Examples
    --------
    >>> import casadi as ca, numpy as np, etmpc
    >>> x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    >>> pendulum = etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(x[1], 9.81 * ca.sin(x[0]) + u), dt=0.05)
    >>> pendulum.nx, pendulum.nu
    (2, 1)
    >>> A, B = pendulum.jacobians([0.1, 0.0], [0.0])
    >>> A.shape, B.shape
    ((2, 2), (2, 1))
    """

    def __init__(self, x, u, x_next, *, name: str = "f", jit: bool = False):
        ca = _casadi()
        _check_symbols(ca, x, u)
        if not isinstance(x_next, (ca.SX, ca.MX, ca.DM)):
            raise InvalidArgumentError(f"x_next: must be a CasADi expression, got {type(x_next).__name__}")
        n, m = x.shape[0], u.shape[0]
        if x_next.shape != (n, 1):
            raise InvalidArgumentError(f"x_next: must have shape ({n}, 1) like x, got {x_next.shape}")
        lam = type(x).sym("lam", n)
        z = ca.vertcat(x, u)
        # Common subexpressions shared: the Jacobians and the Hessian evaluated together cost
        # about what the Hessian alone does.
        opts: dict[str, object] = {"cse": True} if isinstance(x, ca.SX) else {}
        jit_dir = None
        if jit:
            # CasADi writes its C source, objects and libraries to jit_options.directory (the
            # working directory by default): a folder of their own under the system's temp, removed
            # once the functions are built (a loaded library needs no file), or failed to build.
            import tempfile

            jit_dir = tempfile.mkdtemp(prefix="etmpc-jit-")
            opts.update(
                {
                    "jit": True,
                    "compiler": "shell",
                    # the folder goes as a whole, below (CasADi would delete the files again
                    # when the functions are freed, and warn that they are gone)
                    "jit_cleanup": False,
                    "jit_options": {"flags": ["-O2"], "verbose": False, "directory": jit_dir, "cleanup": False},
                }
            )
        try:
            jac = [ca.jacobian(x_next, x), ca.jacobian(x_next, u)]
            hess = ca.hessian(ca.dot(lam, x_next), z)[0]
            self._f = ca.Function(name, [x, u], [x_next], opts)
            self._jac = ca.Function(f"{name}_jac", [x, u], jac, opts)
            self._hess = ca.Function(f"{name}_hess", [x, u, lam], [hess], opts)
            self._derivatives = ca.Function(f"{name}_derivatives", [x, u, lam], [*jac, hess], opts)
        except RuntimeError as exc:
            if jit and "jit" in str(exc).lower():
                raise InvalidArgumentError(
                    f"jit: compiling the model failed (is a C compiler on PATH?): {exc}"
                ) from None
            raise InvalidArgumentError(f"x_next: must be an expression of x and u only ({exc})") from None
        finally:
            if jit_dir is not None:
                _remove_jit_dir(self, jit_dir)
        self._n, self._m = n, m
        self._batched: dict[int, tuple] = {}
        # x_next affine in (x, u): its Jacobian does not depend on them (the MPC is one QP then),
        # and no piecewise operation hides in it (the Jacobian of sign(v) is 0, symbolically)
        self.is_affine = not ca.depends_on(ca.jacobian(x_next, z), z) and not _has_piecewise(ca, x, u, x_next)

    @classmethod
    def from_ode(
        cls, x, u, xdot, dt: float, method: str = "rk4", substeps: int = 1, *, name: str = "f", jit: bool = False
    ) -> CasadiSystem:
        """A system from an ODE ẋ = xdot(x, u), discretised over one sample with the input held.

        Parameters
        ----------
        x : casadi.SX or casadi.MX, shape (n, 1)
            The state symbols.
        u : casadi.SX or casadi.MX, shape (m, 1)
            The input symbols.
        xdot : casadi expression, shape (n, 1)
            ẋ as an expression of ``x`` and ``u``.
        dt : float
            The sample time T > 0 (seconds, or the ODE's time unit); stored as ``dt``.
        method : {"rk4", "euler"}, default "rk4"
            The integrator of each substep (classic Runge–Kutta 4, or explicit Euler).
        substeps : int, default 1
            Integrator steps per sample, each of ``dt / substeps``.
        name : str, default "f"
            The CasADi functions' name.
        jit : bool, default False
            Compile to machine code (see the class).

        Returns
        -------
        CasadiSystem
            x⁺ = x after ``substeps`` steps of ``method`` from x with u held (zero-order hold).
        """
        ca = _casadi()
        if not (
            isinstance(dt, (int, float, np.floating, np.integer))
            and not isinstance(dt, bool)
            and np.isfinite(dt)
            and dt > 0
        ):
            raise InvalidArgumentError(f"dt: must be a finite number > 0, got {dt!r}")
        if method not in _METHODS:
            raise InvalidArgumentError(f"method: must be one of {_METHODS}, got {method!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise InvalidArgumentError(f"substeps: must be an integer >= 1, got {substeps!r}")
        _check_symbols(ca, x, u)
        if not isinstance(xdot, (ca.SX, ca.MX, ca.DM)) or xdot.shape != x.shape:
            got = getattr(xdot, "shape", type(xdot).__name__)
            raise InvalidArgumentError(f"xdot: must be a CasADi expression of the shape of x {x.shape}, got {got}")
        try:
            rhs = ca.Function("ode", [x, u], [xdot])
        except RuntimeError as exc:
            raise InvalidArgumentError(f"xdot: must be an expression of x and u only ({exc})") from None
        h = float(dt) / int(substeps)
        xk = x
        for _ in range(int(substeps)):
            if method == "euler":
                xk = xk + h * rhs(xk, u)
            else:
                k1 = rhs(xk, u)
                k2 = rhs(xk + h / 2 * k1, u)
                k3 = rhs(xk + h / 2 * k2, u)
                k4 = rhs(xk + h * k3, u)
                xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        sys = cls(x, u, xk, name=name, jit=jit)
        sys.dt = float(dt)
        return sys

    dt: float = 1.0
    """The sample time (set by :meth:`from_ode`; 1 for a discrete-time model)."""
    is_affine: bool = False
    """Whether x_next is affine in (x, u); the MPC then solves one exact QP. An expression with
    a piecewise operation (``sign``, ``if_else``, ``fabs``, ``fmin``/``fmax``, ``floor``,
    comparisons, ...) is not, even where its Jacobian does not depend on (x, u)."""

    @property
    def nx(self) -> int:
        """n, the number of states."""
        return self._n

    @property
    def nu(self) -> int:
        """m, the number of inputs."""
        return self._m

    def _point(self, x, u):
        x = to_float("x", x).reshape(-1)
        u = to_float("u", u).reshape(-1)
        if x.shape != (self._n,):
            raise InvalidArgumentError(f"x: expected {self._n} states, got {x.size}")
        if u.shape != (self._m,):
            raise InvalidArgumentError(f"u: expected {self._m} inputs, got {u.size}")
        return x, u

    def _stages(self, X, U, LAM=None):
        """The batch arguments as (N, n), (N, m) (and (N, n)) arrays, N >= 1 shared; a 1-D array
        is one column where that width is 1. An error names the argument and the shape wanted."""
        arrays = [("X", X, self._n), ("U", U, self._m)] + ([] if LAM is None else [("LAM", LAM, self._n)])
        out, N = [], None
        for name, value, width in arrays:
            arr = to_float(name, value)
            if arr.ndim == 1 and width == 1:
                arr = arr.reshape(-1, 1)
            if arr.ndim != 2 or arr.shape[1] != width or arr.shape[0] < 1 or (N is not None and arr.shape[0] != N):
                want = f"(N, {width}) with N >= 1" if N is None else f"({N}, {width}) (N = {N} stages, as X)"
                raise InvalidArgumentError(f"{name}: expected shape {want}, got {arr.shape}")
            N = arr.shape[0]
            out.append(arr)
        return out

    def f(self, x, u) -> np.ndarray:
        """The next state x⁺ = f(x, u).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u : array_like, shape (m,)
            The input.

        Returns
        -------
        numpy.ndarray, shape (n,)
        """
        x, u = self._point(x, u)
        return self._f(x, u).full().reshape(-1)

    def jacobians(self, x, u) -> tuple[np.ndarray, np.ndarray]:
        """The Jacobians of f at (x, u).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u : array_like, shape (m,)
            The input.

        Returns
        -------
        A : numpy.ndarray, shape (n, n)
            ∂f/∂x.
        B : numpy.ndarray, shape (n, m)
            ∂f/∂u.
        """
        x, u = self._point(x, u)
        A, B = self._jac(x, u)
        return A.full(), B.full()

    def hessian(self, x, u, lam) -> np.ndarray:
        """The Hessian of λᵀf over z = (x, u): Σᵣ lamᵣ ∇²fᵣ.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u : array_like, shape (m,)
            The input.
        lam : array_like, shape (n,)
            The weights λ (the SQP's dynamics multipliers).

        Returns
        -------
        numpy.ndarray, shape (n+m, n+m)
        """
        x, u = self._point(x, u)
        lam = to_float("lam", lam).reshape(-1)
        if lam.shape != (self._n,):
            raise InvalidArgumentError(f"lam: expected {self._n} weights, got {lam.size}")
        return self._hess(x, u, lam).full()

    def _maps(self, N: int):
        """f, the Jacobians, the Hessian and the derivatives mapped over N stages, and the N-step
        rollout, each a callable of arrays returning its results as arrays."""
        if N not in self._batched:
            ca = _casadi()
            funs = (
                self._f.map(N),
                self._jac.map(N),
                self._hess.map(N),
                self._f.mapaccum(N),
                self._derivatives.map(N),
            )
            self._batched[N] = tuple(_Evaluator(ca, fun) for fun in funs)
        return self._batched[N]

    def _stage_evaluators(self, N: int):
        """f, the Jacobians, the derivatives (A, B, H) mapped over N stages and the N-step
        rollout, as the buffers the MPC's core evaluates through directly: the checks and copies
        of :meth:`f_batch` and the other batch methods cost about as much as CasADi's own
        evaluation of f."""
        f, jacobians, _, rollout, derivatives = self._maps(N)
        return f, jacobians, derivatives, rollout

    def __getstate__(self):
        # the mapped functions' buffers and locks are made again where they are needed
        return {**self.__dict__, "_batched": {}}

    def f_batch(self, X, U) -> np.ndarray:
        """f at N stages in one call.

        Parameters
        ----------
        X : array_like, shape (N, n)
            The states.
        U : array_like, shape (N, m)
            The inputs.

        Returns
        -------
        numpy.ndarray, shape (N, n)
            Row k is f(X[k], U[k]).
        """
        X, U = self._stages(X, U)
        (F,) = self._maps(X.shape[0])[0](X.T, U.T)
        return F.T

    def jacobians_batch(self, X, U) -> tuple[np.ndarray, np.ndarray]:
        """The Jacobians at N stages in one call.

        Parameters
        ----------
        X : array_like, shape (N, n)
            The states.
        U : array_like, shape (N, m)
            The inputs.

        Returns
        -------
        A : numpy.ndarray, shape (N, n, n)
            ∂f/∂x at each stage.
        B : numpy.ndarray, shape (N, n, m)
            ∂f/∂u at each stage.
        """
        X, U = self._stages(X, U)
        N, n, m = X.shape[0], self._n, self._m
        A, B = self._maps(N)[1](X.T, U.T)
        # Mapped outputs are concatenated horizontally: stage k is columns k·n … (k+1)·n.
        return A.reshape(n, N, n).transpose(1, 0, 2), B.reshape(n, N, m).transpose(1, 0, 2)

    def hessian_batch(self, X, U, LAM) -> np.ndarray:
        """The Hessians of λᵀf at N stages in one call.

        Parameters
        ----------
        X : array_like, shape (N, n)
            The states.
        U : array_like, shape (N, m)
            The inputs.
        LAM : array_like, shape (N, n)
            The weights λ of each stage.

        Returns
        -------
        numpy.ndarray, shape (N, n+m, n+m)
        """
        X, U, LAM = self._stages(X, U, LAM)
        N, d = X.shape[0], self._n + self._m
        (H,) = self._maps(N)[2](X.T, U.T, LAM.T)
        return H.reshape(d, N, d).transpose(1, 0, 2)

    def derivatives_batch(self, X, U, LAM):
        """The Jacobians and the Hessians of λᵀf at N stages in one call: what an SQP iteration
        needs (common subexpressions shared, so about the cost of the Hessians alone).

        Parameters
        ----------
        X : array_like, shape (N, n)
            The states.
        U : array_like, shape (N, m)
            The inputs.
        LAM : array_like, shape (N, n)
            The weights λ of each stage.

        Returns
        -------
        A : numpy.ndarray, shape (N, n, n)
        B : numpy.ndarray, shape (N, n, m)
        H : numpy.ndarray, shape (N, n+m, n+m)
        """
        X, U, LAM = self._stages(X, U, LAM)
        N, n, m = X.shape[0], self._n, self._m
        d = n + m
        A, B, H = self._maps(N)[4](X.T, U.T, LAM.T)
        return (
            A.reshape(n, N, n).transpose(1, 0, 2),
            B.reshape(n, N, m).transpose(1, 0, 2),
            H.reshape(d, N, d).transpose(1, 0, 2),
        )

    def rollout(self, x0, U) -> np.ndarray:
        """The rollout x0, f(x0, u0), … in one call (``Function.mapaccum``).

        Parameters
        ----------
        x0 : array_like, shape (n,)
            The initial state.
        U : array_like, shape (N, m)
            The inputs.

        Returns
        -------
        numpy.ndarray, shape (N+1, n)
        """
        x0 = to_float("x0", x0).reshape(-1)
        if x0.shape != (self._n,):
            raise InvalidArgumentError(f"x0: expected {self._n} states, got {x0.size}")
        U = to_float("U", U)
        if U.ndim == 1 and self._m == 1:
            U = U.reshape(-1, 1)
        if U.ndim != 2 or U.shape[1] != self._m or U.shape[0] < 1:
            raise InvalidArgumentError(f"U: expected shape (N, {self._m}) with N >= 1, got {U.shape}")
        (X,) = self._maps(U.shape[0])[3](x0, U.T)
        return np.vstack([x0.reshape(1, -1), X.T])

    def __repr__(self) -> str:
        return f"CasadiSystem(nx={self._n}, nu={self._m})"
