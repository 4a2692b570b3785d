"""A plug-in whose import fails (tested: refused in one line, not a traceback)."""

raise RuntimeError("no robot here")
