"""fmpy callbacks with a Python logger, shared by the FMU test files."""
from fmpy import calloc, free  # restype c_void_p: safe allocators for our callbacks
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)

_KEEP_ALIVE = []


class Logger:
    """Messages as the FMU sends them (% escaped as %%), with their status."""

    def __init__(self):
        self.messages = []
        self.cb = fmi2CallbackFunctions()
        self.cb.logger = fmi2CallbackLoggerTYPE(self._log)
        self.cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # No fmpy.logging.addLoggerProxy here: it keeps one global pointer to the last logger,
        # which dangles once that Logger is collected (heap corruption in later tests). The
        # structures are kept alive because an FMU may still log when its Logger is gone.
        _KEEP_ALIVE.append(self.cb)

    def _log(self, env, name, status, category, message):
        self.messages.append((status, message.decode("utf-8", "replace")))

    def text(self, status=None):
        return "\n".join(m for s, m in self.messages if status is None or s == status)
