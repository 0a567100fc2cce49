"""Evaluation suites: small registered objects (:class:`Suite`), one file each.

The built-in ones register themselves when imported below, in the order ``--suite all`` runs them. A new suite is a
new module here with a ``@register_suite`` :class:`Suite` subclass and one import line below (``base.py`` says
what a suite declares); a script or a test registers its own with :func:`register_suite` before calling
:func:`legged_jump.eval.cli.main`.
"""

from legged_jump.eval.suites.base import (
    CellRequest,
    Suite,
    find_suite,
    get_suite,
    grid_suites,
    parse_suites,
    plank_score,
    register_suite,
    registered_suites,
    report_form,
    start_height,
    suite_names,
    unregister_suite,
)

# The built-in suites, one line each, in the order --suite all runs them (each module registers its suite on
# import, so this order is the registry's: the sorter is kept off it)
# isort: off
from legged_jump.eval.suites import landing  # noqa: F401
from legged_jump.eval.suites import slippery  # noqa: F401
from legged_jump.eval.suites import band  # noqa: F401
from legged_jump.eval.suites import flat  # noqa: F401
from legged_jump.eval.suites import band_sweep  # noqa: F401
# isort: on

__all__ = [
    "CellRequest",
    "Suite",
    "find_suite",
    "get_suite",
    "grid_suites",
    "parse_suites",
    "plank_score",
    "register_suite",
    "registered_suites",
    "report_form",
    "start_height",
    "suite_names",
    "unregister_suite",
]
