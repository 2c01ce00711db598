"""analysis: from the study export (the CSV contract of study_app/contract.toml) to the paper's
statistics: ratings and the overall rating, tests between methods, weighted NASA-TLX, VR UX,
correlations, and a self-contained report; and simulated exports for tests and planning."""
