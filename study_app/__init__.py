"""study_app: the A/B study runner: protocols and questionnaires as data, ordering, a crash-safe
SQLite store, the server and dashboard, the WebXR client with its desktop fallback, the export
the analysis reads (contract.toml), and the tagging editor (`lipsync edit`)."""
