"""analysis: see the open issues; this package is a placeholder until its issue lands."""
