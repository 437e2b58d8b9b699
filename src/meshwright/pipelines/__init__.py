"""pipelines: config -> run -> output folder with artifacts, metrics.json and report.html."""
