"""fjfsim's built-in model extensions, registered under the entry-point group ``fjfsim.extensions``
exactly as a third-party package would register its own (see :mod:`fjfsim.extensions`)."""
