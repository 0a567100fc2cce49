"""Ctrl-C and SIGTERM during planning: flag-only signal handlers, and the places that act on the flag.

Why flag-only: most of a solve's time is spent in CasADi's C++ code (building the SX graph, nlpsol's construction,
IPOPT), and CasADi runs Python's signal handlers from inside it (``PyErr_CheckSignals`` before each function
evaluation). A handler that raises there -- Python's default one raises KeyboardInterrupt -- makes the exception
surface inside C code: IPOPT took it for a failed evaluation and backtracked (the interrupt was lost and the solve ran
on to its CPU-time limit), and about 1 time in 45 CasADi's wrapper returned with the exception set and Python raised a
``SystemError`` traceback instead. Here the handler only records which signal came (``StopRequest``); nothing is raised
where C code could see it. The flag is acted on in Python code of this package only:

* IPOPT's per-iteration callback (``IpoptStop``, CasADi's ``iteration_callback``) returns "stop" once the flag is set:
  IPOPT ends cooperatively after the iteration it is in, with status ``User_Requested_Stop``;
* ``checkpoint`` between the stages of the NLP build (per knot, around each symbolic derivative, before and after
  nlpsol's construction and each compile) and of a solve raises ``PlanningInterrupted``;
* leaving the outermost ``stop_on_signals`` block raises it too if the flag was set after the last checkpoint, so a
  stop signal is never lost and a solve never returns a plan after one.

``PlanningInterrupted`` is a ``KeyboardInterrupt`` (callers that stop on Ctrl-C stop on it) carrying the signal, so the
CLI prints one line and exits 128 + signal (130 for Ctrl-C, 143 for SIGTERM). Nothing is written before the solve has
succeeded, and every file write is atomic, so an interrupt leaves no half-written plan or cache file.

The handlers are installed only in the main thread and only over Python's defaults (``default_int_handler`` for
SIGINT, ``SIG_DFL`` for SIGTERM): a caller with its own handling, or a shell's background job with SIGINT ignored, keeps
it. Blocks nest: an inner block (``JumpPlanner.solve`` inside the CLI's) shares the outer block's flag.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

import casadi as ca

__all__ = [
    "STOP_SIGNALS",
    "IpoptStop",
    "PlanningInterrupted",
    "StopRequest",
    "checkpoint",
    "stop_on_signals",
    "stop_requested",
]

#: The signals a planning run stops on, with the name its message gives them.
STOP_SIGNALS: dict[int, str] = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}
#: Python's own disposition of each: the handler is installed only over these.
_DEFAULTS = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}


class PlanningInterrupted(KeyboardInterrupt):
    """A solve stopped by SIGINT or SIGTERM (``signum``); ``exit_code`` is the shell's 128 + signal."""

    def __init__(self, message: str, signum: int = signal.SIGINT) -> None:
        super().__init__(message)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class StopRequest:
    """What the flag-only handler records: the first stop signal that came while a block was active (None: none)."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str:
        """"Ctrl-C" or "SIGTERM" (the signal's own name for another one)."""
        if self.signum is None:
            return ""
        return STOP_SIGNALS.get(self.signum) or signal.Signals(self.signum).name

    def check(self, what: str) -> None:
        """Raise ``PlanningInterrupted("<what> interrupted (<signal>)")`` if a stop signal came."""
        if self.signum is not None:
            raise PlanningInterrupted(f"{what} interrupted ({self.name})", self.signum)


#: The active blocks' request (one per process: nested blocks share the outermost one's).
_ACTIVE: list[StopRequest] = []


def stop_requested() -> bool:
    """Whether a stop signal came while a ``stop_on_signals`` block is active (IPOPT's callback asks this)."""
    return bool(_ACTIVE) and bool(_ACTIVE[-1])


def checkpoint(what: str) -> None:
    """Raise ``PlanningInterrupted`` if a stop signal came (a no-op outside ``stop_on_signals``): called between the
    stages of the NLP build and of a solve, where raising cannot end up inside CasADi's C++ code."""
    if _ACTIVE:
        _ACTIVE[-1].check(what)


@contextmanager
def stop_on_signals(what: str = "planning", restore: bool = True) -> Iterator[StopRequest]:
    """Flag-only SIGINT and SIGTERM handlers while the block runs (see the module docstring).

    ``what`` names the work in the message of the ``PlanningInterrupted`` raised on leaving the block normally after a
    signal that no checkpoint saw. ``restore=False`` leaves the flag-only handlers installed after the block: for a
    script that exits right after it, so that a signal in its last instructions changes nothing instead of meeting
    Python's default handler (a KeyboardInterrupt traceback after the outcome was printed).
    """
    nested = bool(_ACTIVE)  # an inner block shares the outer one's flag; the outer one restores the handlers
    request = _ACTIVE[-1] if nested else StopRequest()
    previous: dict[int, object] = {}
    if not nested:
        if threading.current_thread() is threading.main_thread():

            def handler(signum: int, frame: FrameType | None) -> None:  # noqa: ARG001 - signal handler signature
                if request.signum is None:
                    request.signum = signum

            for sig, default in _DEFAULTS.items():
                if signal.getsignal(sig) is default:
                    previous[sig] = signal.signal(sig, handler)
        _ACTIVE.append(request)
    try:
        yield request
    except Exception as exc:
        # an error the stop caused (a compiler killed by the terminal's Ctrl-C, say) is reported as the stop
        if request:
            raise PlanningInterrupted(f"{what} interrupted ({request.name})", request.signum) from exc
        raise
    finally:
        if not nested:
            _ACTIVE.remove(request)
            if restore:
                for sig, handler_before in previous.items():
                    signal.signal(sig, handler_before)
    request.check(what)


class IpoptStop(ca.Callback):
    """CasADi's ``iteration_callback`` for one NLP: returns 1 (IPOPT: ``User_Requested_Stop``) once a stop signal has
    come, 0 otherwise. It reads only the flag; IPOPT's iterate, passed in by CasADi, is not used."""

    def __init__(self, n_x: int, n_g: int, n_p: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": n_x, "lam_x": n_x, "g": n_g, "lam_g": n_g, "lam_p": n_p, "f": 1}
        self.construct("ipopt_stop", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:  # noqa: ARG002 - one output
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        size = self._sizes[ca.nlpsol_out(i)]
        return ca.Sparsity.dense(size, 1) if size else ca.Sparsity(0, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:  # noqa: ARG002 - one output
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg: list) -> list:  # noqa: ARG002 - the iterate is not needed
        return [1.0 if stop_requested() else 0.0]
