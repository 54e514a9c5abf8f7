"""DAQP's own C API, called on problem buffers that the caller keeps.

``daqp.Model`` wraps a DAQP workspace. Each of its ``update`` and ``solve`` calls converts
every argument, copies the solution and the dual iterate, and builds an info dict. For
the controller's 7-14-joint QPs that wrapper work is about half of the ~10 µs a solve
takes. :class:`DirectModel` makes the same C calls as ``daqp.Model``, in the same order
and with the same update masks:
- ``allocate_daqp_settings``, then ``setup_daqp_main`` on set-up;
- ``daqp_update_ldp`` on an update;
- ``daqp_solve``.

It makes them through ``ctypes`` on the extension module's exported symbols, with the
problem's pointers set once per buffer and the GIL held (the Model releases it). The
solutions are therefore bit-identical to the Model's (``tests/control/test_daqp_direct.py``).

The structs below mirror DAQP 0.11.0's ``types.h`` and ``api.h``. Their sizes and offsets
are the C compiler's for those headers, and the tests check them. For any other DAQP
release, :func:`available` is False and ``qp.py`` keeps ``daqp.Model``.
"""

from __future__ import annotations

import ctypes
from ctypes import POINTER, Structure, byref, c_double, c_int, c_void_p
from importlib import metadata

import numpy as np

#: the DAQP release whose struct layouts this module mirrors
LAYOUT_VERSION = "0.11.0"

# DAQP_UPDATE_* (constants.h)
UPDATE_RINV, UPDATE_M, UPDATE_V, UPDATE_D, UPDATE_SENSE = 1, 2, 4, 8, 16
#: :meth:`DirectModel.update`'s flag for an array it cannot point at (not C-contiguous float64)
NOT_USABLE = -1000


class Problem(Structure):
    """DAQPProblem (types.h): min ½xᵀHx + fᵀx s.t. blower ≤ [x; A x] ≤ bupper."""

    _fields_ = [("n", c_int), ("m", c_int), ("ms", c_int),
                ("H", c_void_p), ("f", c_void_p), ("A", c_void_p),
                ("bupper", c_void_p), ("blower", c_void_p), ("sense", c_void_p),
                ("break_points", c_void_p), ("nh", c_int), ("problem_type", c_int)]


class Result(Structure):
    """DAQPResult (api.h)."""

    _fields_ = [("x", c_void_p), ("lam", c_void_p), ("fval", c_double), ("soft_slack", c_double),
                ("exitflag", c_int), ("iter", c_int), ("nodes", c_int),
                ("solve_time", c_double), ("setup_time", c_double)]


_P = c_void_p


class Workspace(Structure):
    """DAQPWorkspace (types.h). Only ``sense`` is read here; the full layout gives its size."""

    _fields_ = [("qp", _P), ("n", c_int), ("m", c_int), ("ms", c_int),
                ("M", _P), ("dupper", _P), ("dlower", _P), ("Rinv", _P), ("v", _P), ("sense", _P),
                ("scaling", _P), ("RinvD", _P), ("x", _P), ("xold", _P), ("lam", _P), ("lam_star", _P),
                ("u", _P), ("fval", c_double), ("L", _P), ("D", _P), ("xldl", _P), ("zldl", _P),
                ("reuse_ind", c_int), ("WS", _P), ("n_active", c_int), ("iterations", c_int),
                ("sing_ind", c_int), ("prox_mask", _P), ("n_prox", c_int), ("soft_slack", c_double),
                ("settings", _P), ("bnb", _P), ("outer_iter", c_int), ("hierarchy", _P), ("avi", _P),
                ("eq", _P), ("timer", _P), ("Mu", _P), ("rho_ls", _P), ("rho_us", _P), ("w_ls", _P),
                ("w_us", _P), ("state", c_int)]


class _Lib:
    """The C functions of the loaded ``daqp`` extension module."""

    def __init__(self, path: str) -> None:
        # PyDLL: the GIL stays held over these microsecond calls (no hand-over to another thread in
        # the middle of a control cycle; 0.3 µs less per call than CDLL's release and reacquire)
        lib = ctypes.PyDLL(path)
        W, Q, R = POINTER(Workspace), POINTER(Problem), POINTER(Result)
        self.allocate_settings = lib.allocate_daqp_settings
        self.allocate_settings.argtypes, self.allocate_settings.restype = [W], None
        self.setup = lib.setup_daqp_main
        self.setup.argtypes, self.setup.restype = [Q, W, POINTER(c_double), c_int], c_int
        self.update = lib.daqp_update_ldp
        self.update.argtypes, self.update.restype = [c_int, W, Q], c_int
        self.solve = lib.daqp_solve
        self.solve.argtypes, self.solve.restype = [R, W], None
        self.free_workspace = lib.free_daqp_workspace
        self.free_workspace.argtypes, self.free_workspace.restype = [W], None
        self.free_ldp = lib.free_daqp_ldp
        self.free_ldp.argtypes, self.free_ldp.restype = [W], None


_LIB: _Lib | None = None
_CHECKED = False


def available() -> bool:
    """True when the installed DAQP is the release these layouts mirror (loaded on first call)."""
    global _LIB, _CHECKED
    if not _CHECKED:
        _CHECKED = True
        try:
            import daqp

            if metadata.version("daqp") == LAYOUT_VERSION and daqp.__file__:
                _LIB = _Lib(daqp.__file__)
        except (metadata.PackageNotFoundError, OSError, AttributeError):  # no such symbols: the Model
            _LIB = None
    return _LIB is not None


def _ptr(a: np.ndarray) -> int:
    return int(a.ctypes.data)


def pointable(*arrays: np.ndarray, dtype: type = np.float64) -> bool:
    """Arrays the C code can be pointed at: C-contiguous, of ``dtype`` (the senses: int32)."""
    return all(a.dtype == dtype and a.flags.c_contiguous for a in arrays)


class DirectModel:
    """One DAQP workspace on caller-kept buffers (the calls of ``daqp.Model``, without its wrapper).

    :meth:`setup` takes the problem's arrays. The model keeps pointers to them and
    references to the arrays, so they must stay C-contiguous float64 (``sense``: int32) and
    must not be reallocated. :meth:`update` passes arrays again: an array that is not the
    one the model holds gets its pointer replaced, as ``Model.update`` does (one it cannot
    point at, or of another shape: :data:`NOT_USABLE`, nothing changed). The solution is
    written into :attr:`x`, which the next solve overwrites."""

    def __init__(self) -> None:
        if not available():
            raise RuntimeError(f"DAQP's C API is used only with daqp {LAYOUT_VERSION}")
        assert _LIB is not None
        self._lib = _LIB
        self._work = Workspace()  # zeroed, as the Model's calloc
        self._wp = byref(self._work)
        self._lib.allocate_settings(self._wp)
        self._allocated = True
        self._qp = Problem()
        self._qpp = byref(self._qp)
        self._res = Result()
        self._resp = byref(self._res)
        self._setup_time = c_double(0.0)
        self._has_model = False
        self._has_solved = False
        self._sense_is_work = False
        self._H: np.ndarray | None = None
        self._f: np.ndarray | None = None
        self._A: np.ndarray | None = None
        self._bu: np.ndarray | None = None
        self._bl: np.ndarray | None = None
        self._sense: np.ndarray | None = None
        self.x = np.zeros(0)
        self._lam = np.zeros(0)

    def __del__(self) -> None:
        """Free what DAQP allocated in the workspace (as the Model's dealloc)."""
        if getattr(self, "_allocated", False):
            self._allocated = False
            self._lib.free_workspace(self._wp)
            self._lib.free_ldp(self._wp)

    def setup(self, H: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray,
              sense: np.ndarray) -> int:
        """``Model.setup(H, f, A, bu, bl, sense)`` (no break points, no warm start): DAQP's flag."""
        if not (pointable(H, f, A, bu, bl) and pointable(sense, dtype=np.int32)):
            raise ValueError("DirectModel needs C-contiguous float64 arrays and int32 senses")
        if self._has_model:  # qp.py makes a new model for a new shape, as it did with daqp.Model
            raise RuntimeError("a DirectModel is set up once")
        mA, n = A.shape
        m = bu.shape[0]
        self._H, self._f, self._A, self._bu, self._bl, self._sense = H, f, A, bu, bl, sense
        self.x = np.zeros(n)
        self._lam = np.zeros(m)
        qp = self._qp
        qp.n, qp.m, qp.ms = n, m, m - mA
        qp.H, qp.f = _ptr(H), _ptr(f)
        qp.A = _ptr(A) if mA else None
        qp.bupper, qp.blower, qp.sense = (_ptr(bu), _ptr(bl), _ptr(sense)) if m else (None, None, None)
        qp.break_points, qp.nh, qp.problem_type = None, 0, 0
        self._res.x = _ptr(self.x)
        self._res.lam = _ptr(self._lam) if m else None
        flag = int(self._lib.setup(self._qpp, self._wp, byref(self._setup_time), 0))
        if flag < 0:  # setup_daqp freed the settings on failure (the Model allocates them again)
            self._lib.allocate_settings(self._wp)
            return flag
        self._has_model = True
        return flag

    def update(self, H: np.ndarray | None, f: np.ndarray, A: np.ndarray | None, bu: np.ndarray,
               bl: np.ndarray) -> int:
        """``Model.update(H=H, f=f, A=A, bupper=bu, blower=bl)`` (None: not passed; the senses
        always left to the model): DAQP's flag."""
        qp = self._qp
        mask = UPDATE_V | UPDATE_D
        if not (f is self._f and bu is self._bu and bl is self._bl and (H is None or H is self._H)
                and (A is None or A is self._A)) and not self._replaceable(H, f, A, bu, bl):
            return NOT_USABLE  # (checked only when an array is new: the held ones were checked)
        if f is not self._f:
            self._f = f
            qp.f = _ptr(f)
        if bu is not self._bu:
            self._bu = bu
            qp.bupper = _ptr(bu)
        if bl is not self._bl:
            self._bl = bl
            qp.blower = _ptr(bl)
        if H is not None:
            mask |= UPDATE_RINV
            if H is not self._H:
                self._H = H
                qp.H = _ptr(H)
        if A is not None:
            mask |= UPDATE_M
            if A is not self._A:
                self._A = A
                qp.A = _ptr(A)
        if mask & (UPDATE_RINV | UPDATE_M):  # the senses of the last solve warm-start this one
            if self._has_solved and not self._sense_is_work:
                qp.sense = self._work.sense
                self._sense_is_work = True
            mask |= UPDATE_SENSE
        return int(self._lib.update(mask, self._wp, self._qpp))

    def _replaceable(self, H: np.ndarray | None, f: np.ndarray, A: np.ndarray | None, bu: np.ndarray,
                     bl: np.ndarray) -> bool:
        """New arrays the problem can point at: C-contiguous float64 of the set-up's shapes (the C
        code reads the set-up's sizes from them; ``Model.update`` ignores an array of another shape,
        this path hands the cycle to the Model instead)."""
        for new, held in ((H, self._H), (f, self._f), (A, self._A), (bu, self._bu), (bl, self._bl)):
            if new is None or new is held:
                continue
            if held is None or new.shape != held.shape or not pointable(new):
                return False
        return True

    def solve(self) -> tuple[int, int]:
        """``daqp_solve``: (exitflag, iterations); the solution is in :attr:`x`."""
        res = self._res
        self._lib.solve(self._resp, self._wp)
        self._has_solved = True
        return res.exitflag, res.iter
