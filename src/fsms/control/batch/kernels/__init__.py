"""The batch engines' compiled code: kernel templates (:mod:`.nonlinear`, :mod:`.linear`),
real modules that :mod:`fsms.control.batch.nonlinear` and :mod:`fsms.control.batch.linear`
compile once per model structure (their generated part, then the template's text), and the
pieces they share (:mod:`.common`, :mod:`.layout`; the structure-independent blocks come
from :mod:`fsms.jit`)."""
