"""The ``aerial`` map plugin (registration; the matcher arrives with its own issue)."""
