"""The defaults the identification commands and their Python functions share: one place,
so ``fsms frf`` and :func:`~fsms.identify.frf.estimate_frf`, ``fsms identify`` and
:func:`~fsms.identify.run.identify_file` cannot drift apart (issue 17: a how-to's Python
snippet on Welch gave zeta 0.0236 where the CLI's LPM gave the true 0.0181).

Each constant names the command and the functions that read it.
"""

from __future__ import annotations

__all__ = ["AUTO_MIN_LPM_LINES", "FRF_ESTIMATOR", "IDENTIFY_ESTIMATOR", "LEVEL"]

#: ``fsms frf --estimator``, :func:`estimate_frf`, :func:`frf_from_record`: Welch H1 (a
#: plain FRF of a record: the spectra and the coherence a user compares with other tools)
FRF_ESTIMATOR = "H1"

#: ``fsms identify --estimator``, :func:`identify_file`: 'auto' -- whole periods when the
#: input is periodic, else the LPM on the whole record (resolution 1/T, no leakage), Welch
#: H1 only when ``nperseg`` asks for it or the record is short.  The rule is
#: :func:`fsms.identify.frf.choose_estimator`; ``frf_from_record(..., estimator='auto')``
#: gives the FRF ``fsms identify`` fits.
IDENTIFY_ESTIMATOR = "auto"

#: 'auto' takes Welch below this many DFT lines (``n // 2``): the LPM needs a few dozen
#: lines in the fitted band
AUTO_MIN_LPM_LINES = 64

#: confidence level of every printed interval (fit_tf, fit_physical, damping_from_decay)
LEVEL = 0.90
