"""The one place ssm (the Linderman lab's state-space models, PyPI ``ssm`` 0.0.1) is imported.

ssm 0.0.1 builds only with cython, numpy and autograd already installed
(``pip install --no-build-isolation ssm``) and imports ``autograd.scipy.misc.logsumexp``, which
autograd has since moved to ``autograd.scipy.special``. :func:`import_ssm` aliases the old module
name to the new one before importing ssm, and silences ssm's tqdm progress bars (they would
flood run logs). ssm is an optional extra: nothing else in the suite imports it.
"""

from __future__ import annotations

import functools
import importlib
import sys
from types import ModuleType

INSTALL_HINT = "make ssm (pip install cython numpy autograd && pip install --no-build-isolation ssm==0.0.1)"
_ALIAS = "autograd.scipy.misc"


class SSMNotInstalledError(ImportError):
    """ssm (or its autograd dependency) is missing; the message names the install command."""


def install_autograd_alias() -> None:
    """Make ``autograd.scipy.misc`` resolve to ``autograd.scipy.special`` (idempotent)."""
    if _ALIAS in sys.modules:
        return
    try:
        importlib.import_module(_ALIAS)
        return  # an autograd old enough to still have it
    except ImportError:
        pass
    special = importlib.import_module("autograd.scipy.special")
    sys.modules[_ALIAS] = special
    scipy_pkg = importlib.import_module("autograd.scipy")
    scipy_pkg.misc = special  # type: ignore[attr-defined]  # attribute access as well as import


def import_ssm() -> ModuleType:
    """Import and return ``ssm`` with the autograd alias installed.

    Raises:
        SSMNotInstalledError: ssm or autograd is not installed.
    """
    try:
        install_autograd_alias()
        ssm = importlib.import_module("ssm")
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in ("ssm", "autograd"):
            raise SSMNotInstalledError(
                f"{exc.name} is not installed (needed by the ssm methods slds, rslds, arhmm): "
                f"run {INSTALL_HINT}"
            ) from exc
        raise
    _silence_progress_bars(ssm)
    return ssm


def _silence_progress_bars(ssm: ModuleType) -> None:
    from tqdm.auto import trange

    quiet = functools.partial(trange, disable=True)
    for name in ("hmm", "lds"):
        module = importlib.import_module(f"ssm.{name}")
        if getattr(module, "trange", None) is not None and not isinstance(module.trange, functools.partial):
            module.trange = quiet
