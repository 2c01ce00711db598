"""lipsync batch: a whole game's or study's dialogue at once, resumable, on every core or a Dask
cluster (manifest.py: the lines; line.py: one line's work; run.py: scheduling, writing, resuming;
report.py: report.csv and report.html)."""
